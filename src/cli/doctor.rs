//! `knowdemo doctor`: the Python stack, the venv, the prepared models, and the Pinocchio/Drake agreement
//! check. Exit 0 only when all is well; every failing item says how to fix it.

use std::process::ExitCode;

use crate::backend::Backend;

/// Arguments of `knowdemo doctor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Random configurations for the Pinocchio/Drake forward-kinematics agreement check.
    #[arg(long, default_value_t = 100)]
    pub configurations: usize,
    /// Seed of those configurations.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The largest Pinocchio/Drake frame translation difference accepted (metres).
pub const AGREEMENT_TOLERANCE_M: f64 = 1e-9;

/// Runs the checks and prints one line per item.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut failures = 0usize;
    let venv = crate::backend::venv_path();
    println!("{:<22} {}", "project", crate::backend::project_root());
    println!("{:<22} {}", "venv", venv.display());
    let backend = match Backend::start() {
        Ok(b) => b,
        Err(e) => {
            println!("{:<22} FAIL {e}", "python");
            println!("\n1 problem: the embedded Python could not start (fix above)");
            return Ok(ExitCode::from(1));
        }
    };
    let env = backend.environment();
    println!(
        "{:<22} ok {} ({})",
        "python",
        env.python_version,
        env.python.display()
    );
    let report =
        match backend.call_json("doctor.report", "doctor", "report", &serde_json::json!({})) {
            Ok(r) => r,
            Err(e) => {
                println!(
                "{:<22} FAIL {e}\n  fix: the venv is broken: remove .venv and run scripts/setup",
                "bridge"
            );
                return Ok(ExitCode::from(1));
            }
        };
    if report["prefix"].as_str() != Some(&*env.venv.to_string_lossy()) {
        failures += 1;
        println!(
            "{:<22} FAIL sys.prefix is {} instead of the venv: the interpreter did not start on the venv",
            "sys.prefix", report["prefix"]
        );
    }
    if let Some(packages) = report["packages"].as_object() {
        for (name, item) in packages {
            match item["version"].as_str() {
                Some(v) => println!("{name:<22} ok {v}"),
                None => {
                    failures += 1;
                    println!(
                        "{name:<22} FAIL {} (fix: run scripts/setup)",
                        item["error"].as_str().unwrap_or("not importable")
                    );
                }
            }
        }
    }
    let models = report["models_dir"].as_str().unwrap_or("?");
    if report["models_ok"].as_bool() == Some(true) {
        println!("{:<22} ok {models}", "prepared panda");
    } else {
        failures += 1;
        println!(
            "{:<22} FAIL {models}: {} (fix: run scripts/setup)",
            "prepared panda",
            report["models_error"].as_str().unwrap_or("missing")
        );
    }
    if failures == 0 {
        let request = serde_json::json!({ "n": args.configurations, "seed": args.seed });
        match backend.call_json("drake.agreement", "drake_robot", "agreement", &request) {
            Ok(a) => {
                let dt = a["max_translation_m"].as_f64().unwrap_or(f64::INFINITY);
                let status = if dt <= AGREEMENT_TOLERANCE_M {
                    "ok"
                } else {
                    "FAIL"
                };
                if dt > AGREEMENT_TOLERANCE_M {
                    failures += 1;
                }
                println!(
                    "{:<22} {status} max frame difference {dt:.2e} m over {} configurations (tolerance {AGREEMENT_TOLERANCE_M:.0e} m); Drake actuators: {}",
                    "pinocchio vs drake", args.configurations, a["drake_actuators"]
                );
            }
            Err(e) => {
                failures += 1;
                println!("{:<22} FAIL {e}", "pinocchio vs drake");
            }
        }
    }
    if failures == 0 {
        println!("\nall is well");
        Ok(ExitCode::SUCCESS)
    } else {
        println!("\n{failures} problem(s): see the FAIL lines above");
        Ok(ExitCode::from(1))
    }
}
