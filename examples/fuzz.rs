//! The stable-toolchain fuzz harness ([`knowdemo::fuzz`]), run by `scripts/fuzz`.
//!
//! - `fuzz [N] [READER...] [--seed S] [--time-limit-s T] [--memory-limit-mib M]`: N inputs (default
//!   1000000) per reader (default: all of knowledge, track, scene, sidecar, urdf, mcap); prints per reader
//!   the inputs, inputs/s, panics, timeouts, broken invariants, inputs over the memory bound and the
//!   largest peak of one input's memory, and the path of every failing input saved (with its replay
//!   command).
//! - `fuzz --replay FILE READER`: runs one saved input and prints what the reader made of it.
//! - `fuzz --save-input READER INDEX [--seed S]`: saves input INDEX of a run (one that aborted it) for
//!   `--replay`.
//!
//! The binary counts allocations ([`knowdemo::fuzz::CountingAlloc`] is its global allocator).
//!
//! Exit 0 when no input failed, 1 when one did, 2 on bad arguments.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use knowdemo::fuzz::{self, Config, CountingAlloc, Reader, Verdict};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const USAGE: &str = "usage: fuzz [N] [READER...] [--seed S] [--time-limit-s T] [--memory-limit-mib M]\n       fuzz --replay FILE READER\n       fuzz --save-input READER INDEX [--seed S]\nreaders: knowledge, track, scene, sidecar, urdf, mcap";

fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 20) as f64
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bad(message: &str) -> ExitCode {
    eprintln!("fuzz: {message}\n{USAGE}");
    ExitCode::from(2)
}

fn replay(file: &Path, reader: Reader, limit: Duration, memory_limit: u64) -> ExitCode {
    match fuzz::replay(reader, file, limit, memory_limit, &root()) {
        Err(e) => {
            eprintln!("fuzz: {e}");
            ExitCode::from(2)
        }
        Ok(r) => {
            println!(
                "{reader}: {} in the place of {} ({:.3} s, peak {:.1} MiB)",
                file.display(),
                r.seed_file.display(),
                r.elapsed.as_secs_f64(),
                mib(r.peak.unwrap_or(0))
            );
            match (&r.failure, &r.verdict) {
                (Some((kind, message)), _) => {
                    println!("FAILED ({kind}): {message}");
                    ExitCode::from(1)
                }
                (None, Some(Verdict::Rejected(message))) => {
                    println!("rejected:\n{message}");
                    ExitCode::SUCCESS
                }
                _ => {
                    println!("accepted");
                    ExitCode::SUCCESS
                }
            }
        }
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut inputs = 1_000_000u64;
    let mut readers = Vec::new();
    let mut seed = 0u64;
    let mut limit = Duration::from_secs(2);
    let mut memory_limit = fuzz::DEFAULT_MEMORY_LIMIT;
    let mut replay_args: Option<(PathBuf, String)> = None;
    let mut save_args: Option<(String, u64)> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--replay" => match (it.next(), it.next()) {
                (Some(f), Some(r)) => replay_args = Some((PathBuf::from(f), r.clone())),
                _ => return bad("--replay needs FILE and READER"),
            },
            "--save-input" => match (it.next(), it.next().and_then(|i| i.parse().ok())) {
                (Some(r), Some(i)) => save_args = Some((r.clone(), i)),
                _ => return bad("--save-input needs READER and a whole-number INDEX"),
            },
            "--memory-limit-mib" => match it.next().and_then(|s| s.parse::<f64>().ok()) {
                Some(m) if m > 0.0 && m.is_finite() && m < 1e12 => {
                    memory_limit = (m * (1u64 << 20) as f64) as u64
                }
                _ => return bad("--memory-limit-mib needs a positive number"),
            },
            "--seed" => match it.next().and_then(|s| s.parse().ok()) {
                Some(s) => seed = s,
                None => return bad("--seed needs a whole number"),
            },
            "--time-limit-s" => match it.next().and_then(|s| s.parse::<f64>().ok()) {
                Some(t) if t > 0.0 && t.is_finite() => limit = Duration::from_secs_f64(t),
                _ => return bad("--time-limit-s needs a positive number"),
            },
            "-h" | "--help" => {
                println!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            other => {
                if let Ok(n) = other.parse::<u64>() {
                    inputs = n;
                } else if let Some(r) = Reader::from_name(other) {
                    readers.push(r);
                } else {
                    return bad(&format!("unknown argument {other:?}"));
                }
            }
        }
    }
    if let Some((file, name)) = replay_args {
        let Some(reader) = Reader::from_name(&name) else {
            return bad(&format!("unknown reader {name:?}"));
        };
        return replay(&file, reader, limit, memory_limit);
    }
    if readers.is_empty() {
        readers = Reader::ALL.to_vec();
    }
    let config = Config {
        seed,
        time_limit: limit,
        memory_limit,
        ..Config::new(&root(), inputs)
    };
    if let Some((name, index)) = save_args {
        let Some(reader) = Reader::from_name(&name) else {
            return bad(&format!("unknown reader {name:?}"));
        };
        return match fuzz::save_input(reader, &config, index) {
            Ok(p) => {
                println!(
                    "{reader} input {index} (seed {seed}) saved as {}\n  replay: scripts/fuzz --replay {} {reader}",
                    p.display(),
                    p.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("fuzz: {e}");
                ExitCode::from(2)
            }
        };
    }
    let mut failed = false;
    for reader in readers {
        let mut last_line = std::time::Instant::now();
        let report = fuzz::run(reader, &config, |p| {
            if let Some(f) = &p.failure {
                eprintln!(
                    "  {}: {} (input {}): {}",
                    p.reader,
                    f.kind,
                    f.index,
                    f.message.lines().next().unwrap_or_default()
                );
            }
            if last_line.elapsed() >= Duration::from_secs(30) {
                last_line = std::time::Instant::now();
                eprintln!(
                    "  {}: {}/{} inputs, {:.0} inputs/s, {} failing",
                    p.reader,
                    p.done,
                    p.total,
                    p.done as f64 / p.elapsed.as_secs_f64().max(1e-9),
                    p.failures
                );
            }
        });
        let report = match report {
            Ok(r) => r,
            Err(e) => {
                eprintln!("fuzz: {e}");
                return ExitCode::from(2);
            }
        };
        println!(
            "{:<9} {} inputs from {} seeds in {:.1} s: {:.0} inputs/s, {} panics, {} timeouts, {} broken \
             invariants, {} over {:.0} MiB ({:.1}% accepted; largest peak {})",
            report.reader.name(),
            report.inputs,
            report.seeds,
            report.elapsed.as_secs_f64(),
            report.rate(),
            report.panics,
            report.timeouts,
            report.invariants,
            report.memory,
            mib(config.memory_limit),
            100.0 * report.accepted as f64 / (report.inputs.max(1)) as f64,
            match report.peak {
                Some((bytes, index)) => format!("{:.1} MiB, input {index}", mib(bytes)),
                None => "not measured".into(),
            }
        );
        for f in &report.failures {
            failed = true;
            let first = f.message.lines().next().unwrap_or_default();
            match &f.saved {
                Some(p) => println!(
                    "  {} (input {}): {first}\n    saved {}; replay: scripts/fuzz --replay {} {}",
                    f.kind,
                    f.index,
                    p.display(),
                    p.display(),
                    report.reader.name()
                ),
                None => println!("  {} (input {}): {first}", f.kind, f.index),
            }
        }
        failed |= !report.clean();
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
