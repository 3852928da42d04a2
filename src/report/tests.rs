//! The report of synthetic datasets, without Python: a finished run with episodes and a failure, a run
//! with no verified episode, an interrupted run known only from its journal.

use std::collections::BTreeMap;
use std::path::Path;

use super::*;
use crate::dataset::journal::{write_journal, write_run, JournalLine, RunFile, RunIdentity};
use crate::dataset::sample::{drawer_storage_episode, with_wrist_camera, Closure};
use crate::dataset::DatasetWriter;
use crate::generate::{AttemptOutcome, AttemptRecord, GenerateSummary};

fn outcome(attempt: usize, failure: Option<&str>, episode: Option<&str>) -> AttemptOutcome {
    AttemptOutcome {
        attempt,
        failure: failure.map(str::to_owned),
        detail: failure.map(|_| "the hand <meets> a wall".to_owned()),
        mode: Some("close:handle:grasped_articulation:handle|open>close".into()),
        episode: episode.map(str::to_owned),
        planning_s: 1.0,
        simulation_s: 2.0,
        sim_time_s: 5.0,
        duration_s: episode.map(|_| 4.0 + attempt as f64),
        path_length_rad: episode.map(|_| 3.0),
        max_jerk: episode.map(|_| 100.0),
        min_clearance_m: episode.map(|_| 0.012),
    }
}

fn record(o: AttemptOutcome) -> AttemptRecord {
    let verified = o.failure.is_none();
    AttemptRecord {
        candidate: true,
        planned: verified,
        simulated: verified,
        predicate_failures: BTreeMap::new(),
        time_s: [("planning".to_string(), 1.0)].into(),
        sim_wall_s: 1.0,
        trajopt: Default::default(),
        outcome: o,
    }
}

fn run_file(attempts: (u64, u64)) -> RunFile {
    RunFile {
        identity: RunIdentity {
            task: "drawer_storage".into(),
            inputs: BTreeMap::new(),
            seed: 7,
            settings: [("--rate".to_string(), "10".to_string())].into(),
        },
        attempts: vec![attempts],
    }
}

/// A finished run of attempts 0..3 in `dir`: 0 and 2 verified (with 4x4 images; 2 with the wrist camera's
/// too), 1 failed.
fn finished_run(dir: &Path) {
    let mut writer = DatasetWriter::open(dir).unwrap();
    writer
        .add_attempt(0, &drawer_storage_episode(20, Closure::HandleGrasp, 4, 4))
        .unwrap();
    writer
        .add_attempt(
            2,
            &with_wrist_camera(drawer_storage_episode(10, Closure::PanelPush, 4, 4)),
        )
        .unwrap();
    write_run(dir, &run_file((0, 3))).unwrap();
    let mut summary = GenerateSummary {
        task: "drawer_storage".into(),
        seed: 7,
        ..GenerateSummary::default()
    };
    summary.add(&record(outcome(
        0,
        None,
        Some("episodes/episode_000000.mcap"),
    )));
    summary.add(&record(outcome(1, Some("contact:gripper_collision"), None)));
    summary.add(&record(outcome(
        2,
        None,
        Some("episodes/episode_000002.mcap"),
    )));
    summary.finish(10.0);
    let text = serde_json::to_string_pretty(&summary).unwrap();
    std::fs::write(dir.join("summary.json"), text).unwrap();
}

/// Returns a fixed page, or refuses attempt 2.
struct FakeReplayer(Vec<u64>);

impl Replayer for FakeReplayer {
    fn replay(&mut self, attempt: u64, episode: &Episode) -> Result<(String, f64), String> {
        self.0.push(attempt);
        if attempt == 2 {
            return Err("no scene".into());
        }
        Ok((
            "<html><body><div id=\"meshcat-pane\"></div></body></html>".into(),
            episode.duration_s(),
        ))
    }
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_finished_run_gets_every_page() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    finished_run(&dir);
    let options = ReportOptions {
        images: 3,
        ..ReportOptions::for_dir(&dir)
    };
    let mut replayer = FakeReplayer(Vec::new());
    let summary = write_report(&dir, &options, Some(&mut replayer)).unwrap();
    assert_eq!(
        replayer.0,
        vec![0, 2],
        "both episodes (two modes) are replayed"
    );
    assert_eq!((summary.episodes, summary.replays), (2, 1));
    assert_eq!(summary.warnings.len(), 1, "{:?}", summary.warnings);
    let index = read(&summary.index);
    assert!(index.contains("<figure id=\"funnel\"><svg"));
    assert!(index.contains("<figure id=\"failures-stage\"><svg"));
    assert!(index.contains("<figure id=\"quality-clearance\"><svg"));
    assert!(index.contains("contact:gripper_collision"));
    assert!(
        index.contains("the hand &lt;meets&gt; a wall"),
        "details are escaped"
    );
    assert!(index.contains("href=\"episodes/episode_000000.html\""));
    assert!(index.contains("href=\"episodes/episode_000000/replay.html\""));
    assert!(!index.contains("href=\"episodes/episode_000002/replay.html\""));
    assert!(!index.contains("id=\"status\"") && !index.contains("id=\"no-verified\""));
    let out = dir.join("report/episodes");
    let page = read(&out.join("episode_000000.html"));
    assert!(page.contains("<iframe class=\"replay\" src=\"episode_000000/replay.html\""));
    assert!(page.contains("<figure id=\"joint-positions\"><svg"));
    let images: Vec<_> = std::fs::read_dir(out.join("episode_000000"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".jpg"))
        .collect();
    assert_eq!(
        images.len(),
        3,
        "the sampled images are written beside the page"
    );
    let replay = read(&out.join("episode_000000/replay.html"));
    assert!(replay.contains("meshcat-pane") && replay.contains("id=\"replay-time\""));
    assert!(!page.contains("id=\"wrist-images\""));
    let refused = read(&out.join("episode_000002.html"));
    assert!(refused.contains("The replay could not be made: no scene"));
    // The episode with the wrist camera shows its strip too, beside the fixed camera's.
    assert!(refused.contains("<h2 id=\"wrist-images\">Wrist camera</h2>"));
    let names: Vec<String> = std::fs::read_dir(out.join("episode_000002"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let count = |prefix: &str| names.iter().filter(|n| n.starts_with(prefix)).count();
    assert_eq!(
        (count("frame_"), count("wrist_frame_")),
        (3, 3),
        "{names:?}"
    );
    for name in names.iter().filter(|n| n.starts_with("wrist_frame_")) {
        assert!(
            refused.contains(&format!("src=\"episode_000002/{name}\"")),
            "{name}"
        );
    }
}

#[test]
fn a_run_without_verified_episodes_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write_run(dir, &run_file((0, 1))).unwrap();
    let mut summary = GenerateSummary::default();
    summary.add(&record(outcome(0, Some("plan:grasp:no_ik"), None)));
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string(&summary).unwrap(),
    )
    .unwrap();
    let written = write_report(dir, &ReportOptions::for_dir(dir), None).unwrap();
    assert_eq!(written.episodes, 0);
    let index = read(&written.index);
    assert!(index.contains("id=\"no-verified\""));
    assert!(index.contains("No episode was recorded."));
    assert!(index.contains("<figure id=\"failures-key\"><svg"));
}

#[test]
fn an_interrupted_run_is_folded_from_its_journal() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write_run(dir, &run_file((0, 5))).unwrap();
    let lines: Vec<JournalLine> = [(0, "contact:a"), (1, "plan:b:c")]
        .into_iter()
        .map(|(attempt, key)| JournalLine {
            attempt,
            session: 0,
            elapsed_s: 3.0 * (attempt + 1) as f64,
            episode: None,
            record: serde_json::to_value(record(outcome(attempt as usize, Some(key), None)))
                .unwrap(),
        })
        .collect();
    write_journal(dir, &lines).unwrap();
    let data = load_run(dir).unwrap();
    assert_eq!(data.status, RunStatus::Unfinished);
    assert_eq!(
        (data.summary.attempts, data.summary.task.as_str()),
        (2, "drawer_storage")
    );
    assert_eq!(data.summary.time_s.get("total"), Some(&6.0));
    let written = write_report(dir, &ReportOptions::for_dir(dir), None).unwrap();
    let index = read(&written.index);
    assert!(index.contains("id=\"status\""));
    assert!(
        index.contains("folds the 2 finished attempt(s) in journal.jsonl (the run was to make 5)")
    );
}

#[test]
fn a_folder_without_a_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let err = write_report(tmp.path(), &ReportOptions::for_dir(tmp.path()), None).unwrap_err();
    assert!(matches!(err, ReportError::NotADataset { .. }), "{err}");
}

#[test]
fn a_recorded_failed_attempt_gets_a_replay() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ds");
    finished_run(&dir);
    // `generate --record-failed` kept attempt 1's rollout.
    let mut writer = DatasetWriter::open(&dir).unwrap();
    let failed = drawer_storage_episode(6, Closure::PanelPush, 4, 4);
    let file = writer.add_failed_attempt(1, &failed).unwrap();
    assert_eq!(file, "failed/attempt_000001.mcap");
    let mut replayer = FakeReplayer(Vec::new());
    let summary = write_report(&dir, &ReportOptions::for_dir(&dir), Some(&mut replayer)).unwrap();
    assert_eq!(
        replayer.0,
        vec![0, 2, 1],
        "the episodes, then the failed attempt"
    );
    assert_eq!(
        summary.replays, 2,
        "episode 0 and failed attempt 1 (episode 2 is refused)"
    );
    assert_eq!(
        summary.episodes, 2,
        "a failed rollout is no episode of the dataset"
    );
    let index = read(&summary.index);
    assert!(
        index.contains(&format!(
            "<a href=\"failed/attempt_000001/replay.html\">3-D replay</a> (0 to {:.1} s of 5.0 s)",
            failed.duration_s()
        )),
        "the replay says how much of the simulated rollout it shows: {index}"
    );
    let page = read(&dir.join("report/failed/attempt_000001/replay.html"));
    assert!(page.contains("meshcat-pane") && page.contains("id=\"replay-time\""));
    // With no failed replays asked for, none is made.
    let mut replayer = FakeReplayer(Vec::new());
    let options = ReportOptions {
        failed_replays: 0,
        out: tmp.path().join("r2"),
        ..ReportOptions::for_dir(&dir)
    };
    write_report(&dir, &options, Some(&mut replayer)).unwrap();
    assert_eq!(replayer.0, vec![0, 2]);
}
