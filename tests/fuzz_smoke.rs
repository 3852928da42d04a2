//! A bounded run of the stable-toolchain fuzz harness (`knowdemo::fuzz`, `scripts/fuzz` for long runs):
//! 2000 mutated inputs per reader, no panic, timeout or broken invariant; and the regression files of what
//! the harness found.

use std::path::{Path, PathBuf};
use std::time::Duration;

use knowdemo::fuzz::{self, Config, CountingAlloc, FailureKind, Reader, Verdict};

// The harness measures each input's memory with the counting allocator, as `scripts/fuzz` does.
#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const INPUTS: u64 = 2000;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn every_reader_survives_mutated_inputs() {
    let artifacts = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-smoke-artifacts");
    let config = Config {
        seed: 21,
        artifacts: artifacts.clone(),
        time_limit: Duration::from_secs(5),
        ..Config::new(&root(), INPUTS)
    };
    let mut problems = Vec::new();
    // One reader after another (the panic hook is process-wide).
    for reader in Reader::ALL {
        let report = fuzz::run(reader, &config, |_| {}).unwrap();
        assert_eq!(report.inputs, INPUTS, "{reader}");
        assert!(report.seeds >= 3, "{reader}: {} seeds", report.seeds);
        // The mutations reach past the first check: some inputs are read whole, most are refused.
        assert!(
            report.accepted > 0 && report.accepted < report.inputs,
            "{reader}: {} of {} accepted",
            report.accepted,
            report.inputs
        );
        let (peak, _) = report.peak.expect("the allocations are counted");
        // Every input allocates (at least its parse), and none comes near the bound.
        assert!(
            peak > 0 && peak < config.memory_limit,
            "{reader}: peak {peak} B"
        );
        println!(
            "{reader}: {} inputs, {:.0}/s, {} accepted, largest peak {:.1} MiB",
            report.inputs,
            report.rate(),
            report.accepted,
            peak as f64 / (1u64 << 20) as f64
        );
        if !report.clean() {
            problems.push(format!(
                "{reader}: {} panics, {} timeouts, {} broken invariants",
                report.panics, report.timeouts, report.invariants
            ));
        }
        for f in &report.failures {
            problems.push(format!(
                "  {} (input {}): {}\n    saved {}; replay: scripts/fuzz --replay {} {reader}",
                f.kind,
                f.index,
                f.message,
                f.saved
                    .as_deref()
                    .unwrap_or(Path::new("(not saved)"))
                    .display(),
                f.saved.as_deref().unwrap_or(Path::new("?")).display(),
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn an_input_holding_more_than_the_memory_bound_fails() {
    // Reading a knowledge file (with its tracks) holds far more than 4 KiB.
    let config = Config {
        seed: 3,
        artifacts: Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-memory-artifacts"),
        memory_limit: 4096,
        ..Config::new(&root(), 40)
    };
    let report = fuzz::run(Reader::Knowledge, &config, |_| {}).unwrap();
    assert!(report.memory > 0, "no input went past 4 KiB");
    assert!(!report.clean());
    let f = report
        .failures
        .iter()
        .find(|f| f.kind == FailureKind::Memory)
        .expect("a memory failure is listed");
    assert!(
        f.message.contains("beyond the bound of 4.0 KiB"),
        "{}",
        f.message
    );
    let saved = f.saved.as_deref().expect("the input is saved");
    // The saved input replays to the same failure under the same bound, and passes under the default.
    let r = fuzz::replay(
        Reader::Knowledge,
        saved,
        Duration::from_secs(5),
        4096,
        &root(),
    )
    .unwrap();
    assert_eq!(r.failure.map(|(k, _)| k), Some(FailureKind::Memory));
    let r = fuzz::replay(
        Reader::Knowledge,
        saved,
        Duration::from_secs(5),
        fuzz::DEFAULT_MEMORY_LIMIT,
        &root(),
    )
    .unwrap();
    assert!(r.failure.is_none(), "{:?}", r.failure);
    assert!(r.peak.is_some_and(|p| p > 4096));
}

#[test]
fn a_saved_input_is_the_run_s_input() {
    // `--save-input` regenerates input i of a run: saving it twice gives the same file.
    let config = Config {
        seed: 9,
        artifacts: Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-save-artifacts"),
        ..Config::new(&root(), 1)
    };
    let a = fuzz::save_input(Reader::Track, &config, 17).unwrap();
    let bytes = std::fs::read(&a).unwrap();
    let b = fuzz::save_input(Reader::Track, &config, 17).unwrap();
    assert_eq!(a, b);
    assert_eq!(std::fs::read(&b).unwrap(), bytes);
    let c = fuzz::save_input(Reader::Track, &config, 18).unwrap();
    assert_ne!(std::fs::read(&c).unwrap(), bytes);
    let seed = std::fs::read_to_string(a.with_extension("seed")).unwrap();
    assert!(seed.trim().ends_with(".json"), "{seed}");
}

#[test]
fn the_same_seed_gives_the_same_run() {
    let config = Config {
        seed: 5,
        artifacts: Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-smoke-artifacts"),
        ..Config::new(&root(), 300)
    };
    let a = fuzz::run(Reader::Sidecar, &config, |_| {}).unwrap();
    let b = fuzz::run(Reader::Sidecar, &config, |_| {}).unwrap();
    assert_eq!(a.accepted, b.accepted);
    let other = fuzz::run(
        Reader::Sidecar,
        &Config {
            seed: 6,
            ..config.clone()
        },
        |_| {},
    )
    .unwrap();
    assert_eq!(other.inputs, a.inputs);
}

/// A replayed regression file: rejected (not a panic), with an error naming the file.
fn rejected(reader: Reader, file: &str) -> String {
    let path = root().join(file);
    let r = fuzz::replay(
        reader,
        &path,
        Duration::from_secs(5),
        fuzz::DEFAULT_MEMORY_LIMIT,
        &root(),
    )
    .unwrap();
    assert!(r.failure.is_none(), "{file}: {:?}", r.failure);
    match r.verdict {
        Some(Verdict::Rejected(m)) => m,
        other => panic!("{file}: {other:?}"),
    }
}

#[test]
fn an_mcap_record_length_near_u64_max_is_an_error_naming_the_file() {
    // A message index record whose length field is u64::MAX: the length is checked against the file's size
    // (mcap's MessageStream overflowed on it and panicked).
    let file = root().join("tests/data/mcap/huge_record_length.mcap");
    let summary = knowdemo::dataset::read_summary(&file).unwrap();
    assert_eq!(summary.frames, 1);
    let err = knowdemo::dataset::read_episode(&file)
        .unwrap_err()
        .to_string();
    assert!(err.contains("huge_record_length.mcap"), "{err}");
    assert!(
        err.contains("opcode 07 length exceeds limit") && err.contains("18446744073709551615"),
        "{err}"
    );
    let replayed = rejected(Reader::Mcap, "tests/data/mcap/huge_record_length.mcap");
    assert!(replayed.contains("length exceeds limit"), "{replayed}");
}

#[test]
fn an_mcap_string_length_near_u32_max_reserves_nothing_for_it() {
    // A channel record in the summary whose topic length reads 0xffffffff: binrw reserved 4 GiB for it
    // before reading a byte (the vendored binrw reserves at most 64 KiB up front).
    let file = root().join("tests/data/mcap/huge_string_length.mcap");
    let err = knowdemo::dataset::read_summary(&file)
        .unwrap_err()
        .to_string();
    assert!(err.contains("huge_string_length.mcap"), "{err}");
    let r = fuzz::replay(
        Reader::Mcap,
        &file,
        Duration::from_secs(5),
        fuzz::DEFAULT_MEMORY_LIMIT,
        &root(),
    )
    .unwrap();
    assert!(r.failure.is_none(), "{:?}", r.failure);
    let peak = r.peak.expect("the allocations are counted");
    assert!(peak < 1 << 20, "the input held {peak} bytes at once");
}
