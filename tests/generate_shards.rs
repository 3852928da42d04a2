//! A generation run as a deterministic function of (task, settings, seed, attempts), through the real
//! binary and stack: shards run with `--attempts` (and another `--jobs`) merge into the same episode and
//! index bytes as one run; merge refuses overlapping shards and shards of another run and reports gaps; a
//! run killed with SIGKILL and resumed equals the uninterrupted one (`scripts/crash-test`); `--resume`
//! with other settings is refused with the setting named.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");

/// The bytes that must be equal: every episode file and the index.
fn contents(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(dir.join("episodes")).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        files.insert(name, std::fs::read(entry.path()).unwrap());
    }
    files.insert(
        "index.jsonl".into(),
        std::fs::read(dir.join("index.jsonl")).unwrap(),
    );
    files
}

fn generate(attempts: &str, out: &Path, extra: &[&str]) -> Output {
    let run = knowdemo()
        .args([
            "generate",
            TASK,
            "--seed",
            "9",
            "--no-images",
            "--attempts",
            attempts,
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    run
}

fn ok(run: Output) -> Output {
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    run
}

fn merge(shards: &[&Path], out: &Path) -> Output {
    knowdemo()
        .args(["dataset", "merge"])
        .args(shards)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn shards_merge_into_the_bytes_of_one_run_and_bad_merges_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    let (all, a, b) = (t.join("all"), t.join("a"), t.join("b"));
    ok(generate("0..3", &all, &["--jobs", "2"]));
    ok(generate("0..1", &a, &["--jobs", "1"]));
    ok(generate("1..3", &b, &["--jobs", "2"]));
    let whole = contents(&all);
    assert!(whole.len() >= 2, "no episode verified: {:?}", whole.keys());
    // episode files are named after their attempt, so shards never collide
    for name in whole.keys().filter(|n| n.ends_with(".mcap")) {
        let n: u64 = name["episode_".len()..name.len() - ".mcap".len()]
            .parse()
            .unwrap();
        assert!(n < 3, "{name}");
    }

    let merged = t.join("merged");
    let run = ok(merge(&[&b, &a], &merged));
    assert!(String::from_utf8_lossy(&run.stdout).contains("attempts 0..3"));
    assert_eq!(
        contents(&merged),
        whole,
        "merged shards differ from one run"
    );
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(merged.join("summary.json")).unwrap()).unwrap();
    let single: serde_json::Value =
        serde_json::from_slice(&std::fs::read(all.join("summary.json")).unwrap()).unwrap();
    for key in ["attempts", "planned", "verified", "modes", "failures"] {
        assert_eq!(s[key], single[key], "summary.{key}");
    }

    // overlap: refused, naming both shards, nothing written
    let run = merge(&[&a, &all], &t.join("overlap"));
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("both hold attempts 0..1"), "{err}");
    assert!(
        err.contains(&*a.to_string_lossy()) && err.contains(&*all.to_string_lossy()),
        "{err}"
    );
    assert!(!t.join("overlap").exists());

    // another run's shard (another --rate): refused with the setting and the shard named
    let other = t.join("other");
    ok(generate("3..4", &other, &["--rate", "5"]));
    let run = merge(&[&a, &other], &t.join("mixed"));
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("--rate") && err.contains(&*other.to_string_lossy()),
        "{err}"
    );
    assert!(!t.join("mixed").exists());

    // a gap: merged, and reported
    let c = t.join("c");
    ok(generate("2..3", &c, &[]));
    let run = ok(merge(&[&a, &c], &t.join("gappy")));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("gaps: attempts 1..2"), "{err}");

    // --resume with another setting, or without --resume into a run's directory: refused, naming it
    let run = generate("0..3", &all, &["--resume", "--rate", "5"]);
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("--rate") && err.contains("run.json"), "{err}");
    let run = generate("0..3", &all, &[]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--resume"));
    // resuming a finished run runs nothing and changes nothing
    ok(generate("0..3", &all, &["--resume"]));
    assert_eq!(contents(&all), whole);
}

#[test]
fn a_run_killed_at_random_moments_and_resumed_equals_the_uninterrupted_run() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/crash-test");
    let run = Command::new(script)
        .args([
            "--kills",
            "2",
            "--attempts",
            "0..2",
            "--seed",
            "4",
            "--rng",
            "1",
        ])
        .args(["--binary", env!("CARGO_BIN_EXE_knowdemo")])
        .output()
        .unwrap();
    let run = ok(run);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("kills survived: 2/2"), "{stdout}");
    assert!(stdout.contains("final dataset identical"), "{stdout}");
}
