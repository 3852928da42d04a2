//! `knowdemo plan` through the real binary and the real stack: the summary's interface fields, the
//! exported trajectories, and bad input.

use std::process::Command;

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

#[test]
fn plan_writes_summary_and_trajectories() {
    let out = tempfile::tempdir().unwrap();
    let task = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");
    let run = knowdemo()
        .args(["plan", task, "--candidates", "2", "--seed", "3", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("complete-task plans"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["task"], "cup_in_drawer");
    assert_eq!(summary["candidates"], 2);
    for key in ["complete_plans", "failures", "time_s"] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    let complete = summary["complete_plans"].as_u64().unwrap();
    let failed: u64 = summary["failures"]
        .as_object()
        .unwrap()
        .values()
        .filter_map(|v| v.as_u64())
        .sum();
    assert_eq!(
        complete + failed,
        2,
        "every candidate is either complete or a counted failure"
    );
    let plans: Vec<_> = std::fs::read_dir(out.path().join("plans"))
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    assert_eq!(
        plans
            .iter()
            .filter(|p| p.extension().is_some_and(|e| e == "csv"))
            .count() as u64,
        complete
    );
    for csv in plans
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
    {
        let text = std::fs::read_to_string(csv).unwrap();
        let header = text.lines().next().unwrap();
        assert!(header.starts_with("time"), "{header}");
        assert!(
            header.contains("q7") && header.contains("gripper") && header.contains("qw"),
            "{header}"
        );
    }
}

#[test]
fn plan_rejects_a_missing_task_with_exit_2() {
    let run = knowdemo()
        .args(["plan", "/nonexistent/task", "--candidates", "1"])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("/nonexistent/task"));
}

#[test]
fn plan_only_replans_the_named_candidate_of_the_same_run() {
    let out = tempfile::tempdir().unwrap();
    let task = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");
    let run = knowdemo()
        .args([
            "plan",
            task,
            "--candidates",
            "3",
            "--seed",
            "3",
            "--only",
            "2",
            "--out",
        ])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["candidates"], 1);
    assert_eq!(summary["outcomes"][0]["candidate"], 2);
    if summary["complete_plans"] == 1 {
        assert!(out.path().join("plans/candidate_002.json").is_file());
    }
}

#[test]
fn plan_rejects_an_only_index_outside_the_run_with_exit_2() {
    let task = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");
    let run = knowdemo()
        .args(["plan", task, "--candidates", "3", "--only", "1,3"])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("--only") && stderr.contains("candidate 3"),
        "{stderr}"
    );
}
