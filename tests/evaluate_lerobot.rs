//! `knowdemo evaluate --policy lerobot:PATH` through the real binary, the real stack and the real lerobot
//! 0.4.4 in the train venv (`scripts/setup-train`, which `scripts/test` runs before these tests; a missing
//! train venv fails them): a one-demonstration Cup-in-Drawer dataset is generated, exported (with
//! `observation.environment_state`) and an ACT policy trained on it for two steps
//! (`knowdemo_bridge.lerobot_train`); that checkpoint drives `evaluate` end to end (its server answers every
//! step, the episodes are recorded and summarised; success is not expected of two training steps). A
//! missing checkpoint, or one whose weights do not load, is refused with exit status 2 naming the path,
//! and nothing is written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn ok(run: &Output) -> String {
    let stdout = String::from_utf8_lossy(&run.stdout).to_string();
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    stdout
}

fn train_python() -> PathBuf {
    let python = knowdemo::evaluate::lerobot::train_python();
    assert!(
        python.is_file(),
        "{} is missing: run scripts/setup-train (scripts/test does)",
        python.display()
    );
    python
}

/// The trained checkpoint, made once.
struct Fixture {
    dir: tempfile::TempDir,
    checkpoint: PathBuf,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let python = train_python();
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        ok(&knowdemo()
            .args([
                "generate",
                TASK,
                "--budget",
                "1",
                "--seed",
                "3",
                "--no-images",
            ])
            .args(["--jobs", "1", "--out"])
            .arg(&data)
            .output()
            .unwrap());
        let export = dir.path().join("lerobot");
        ok(&knowdemo()
            .args(["export", "lerobot"])
            .arg(&data)
            .arg("--out")
            .arg(&export)
            .output()
            .unwrap());
        let info = json(&export.join("meta/info.json"));
        let env = &info["features"]["observation.environment_state"];
        // three objects' poses, then the cabinet's drawer joint
        assert_eq!(env["shape"], serde_json::json!([22]), "{env}");
        assert_eq!(env["names"][14], "cup.x");
        assert_eq!(env["names"][21], "cabinet/drawer_joint");
        let train = dir.path().join("train");
        let stdout = ok(&Command::new(python)
            .args(["-m", "knowdemo_bridge.lerobot_train", "--dataset"])
            .arg(&export)
            .arg("--out")
            .arg(&train)
            .args(["--steps", "2", "--batch-size", "8", "--dim-model", "32"])
            .args([
                "--layers",
                "1",
                "--chunk-size",
                "4",
                "--n-action-steps",
                "2",
            ])
            .env("PYTHONPATH", Path::new(ROOT).join("python_bridge"))
            .env("HF_HUB_OFFLINE", "1")
            .output()
            .unwrap());
        let report: serde_json::Value =
            serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
        assert_eq!(report["steps"], 2, "{report}");
        let checkpoint = train.join("pretrained_model");
        for name in [
            "config.json",
            "model.safetensors",
            "policy_preprocessor.json",
        ] {
            assert!(checkpoint.join(name).is_file(), "{name}");
        }
        Fixture { dir, checkpoint }
    })
}

#[test]
fn a_lerobot_checkpoint_drives_the_evaluation_end_to_end() {
    let f = fixture();
    let out = f.dir.path().join("eval");
    let policy = format!("lerobot:{}", f.checkpoint.display());
    let run = knowdemo()
        .args(["evaluate", TASK, "--policy", &policy, "--seed", "11"])
        .args([
            "--episodes",
            "2",
            "--max-steps",
            "8",
            "--no-images",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = ok(&run);
    assert!(stdout.contains("success:"), "{stdout}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["policy"], policy.as_str());
    assert_eq!(s["episodes"], 2, "{s:#}");
    for r in s["results"].as_array().unwrap() {
        // the server answered every step: the loop ran to the step limit, no policy failure
        assert_eq!(r["steps"], 8, "{r:#}");
        assert_eq!(r["end"], "max_steps", "{r:#}");
        let failure = r["failure"].as_str().unwrap_or("");
        assert!(!failure.starts_with("policy:"), "{r:#}");
        let file = out.join(r["file"].as_str().unwrap());
        assert!(file.is_file(), "{}", file.display());
    }
    let ls = ok(&knowdemo()
        .args(["dataset", "ls"])
        .arg(&out)
        .output()
        .unwrap());
    assert!(ls.contains("2 episode(s)"), "{ls}");
}

/// Exit status 2, the path in the message, and no `--out`.
fn refused(checkpoint: &Path, out: &Path) {
    let run = knowdemo()
        .args([
            "evaluate",
            TASK,
            "--episodes",
            "1",
            "--no-images",
            "--policy",
        ])
        .arg(format!("lerobot:{}", checkpoint.display()))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(&checkpoint.display().to_string()),
        "{stderr}"
    );
    assert!(!out.exists(), "{} was written", out.display());
}

#[test]
fn a_missing_checkpoint_is_refused_naming_the_path() {
    let dir = tempfile::tempdir().unwrap();
    refused(
        &dir.path().join("no_such_checkpoint"),
        &dir.path().join("eval"),
    );
}

#[test]
fn a_checkpoint_whose_weights_do_not_load_is_refused_naming_the_path() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken_model");
    std::fs::create_dir(&broken).unwrap();
    for entry in std::fs::read_dir(&f.checkpoint).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), broken.join(entry.file_name())).unwrap();
    }
    std::fs::write(broken.join("model.safetensors"), b"not safetensors").unwrap();
    refused(&broken, &dir.path().join("eval"));
}
