//! Turned furniture: copies of the bundled Cup-in-Drawer and Drawer Storage tasks with their whole workspace
//! (every entity and the camera) turned about the robot base's vertical axis, so the cabinet stands at
//! 30-150 degrees to the world axes. Its drawer still gets placements, and generated rollouts verify their
//! clearance and containment predicates (measured in the parts' own frames, not by world boxes).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Copies `models/tasks/<task>` to `dir` with every entity pose and the camera turned by `deg` about the
/// world z axis through the robot base; asset paths are made absolute.
fn turned_copy(task: &str, deg: f64, dir: &Path) {
    let src = root().join("models/tasks").join(task);
    std::fs::create_dir_all(dir.join("motion")).unwrap();
    std::fs::copy(src.join("knowledge.json"), dir.join("knowledge.json")).unwrap();
    for e in std::fs::read_dir(src.join("motion")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join("motion").join(e.file_name())).unwrap();
    }
    let text = std::fs::read_to_string(src.join("scene.json")).unwrap();
    let mut scene: Value = serde_json::from_str(&text).unwrap();
    let (s, c) = deg.to_radians().sin_cos();
    let turn = |p: &mut Value| {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        p[0] = (c * x - s * y).into();
        p[1] = (s * x + c * y).into();
    };
    let absolute = |v: &mut Value| {
        let p = src.join(v.as_str().unwrap());
        *v = Value::String(p.to_str().unwrap().to_string());
    };
    absolute(&mut scene["robot"]["urdf"]);
    if scene["camera"]["background"].is_string() {
        absolute(&mut scene["camera"]["background"]);
    }
    for e in scene["entities"].as_array_mut().unwrap() {
        absolute(&mut e["asset"]);
        turn(&mut e["pose"]["xyz"]);
        let yaw = e["pose"]["rpy"][2].as_f64().unwrap();
        e["pose"]["rpy"][2] = (yaw + deg.to_radians()).into();
    }
    turn(&mut scene["camera"]["look_at"]["eye"]);
    turn(&mut scene["camera"]["look_at"]["target"]);
    std::fs::write(
        dir.join("scene.json"),
        serde_json::to_string_pretty(&scene).unwrap(),
    )
    .unwrap();
}

fn knowdemo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
        .args(args)
        .output()
        .unwrap()
}

/// The `#k combination [c]: candidate` / `rejected at <stage> (<code>)` line of each attempt.
fn attempt_lines(stdout: &str) -> Vec<String> {
    stdout
        .lines()
        .map(str::trim)
        .filter(|l| l.starts_with('#'))
        .map(|l| l.split(" in ").next().unwrap_or(l).to_string())
        .collect()
}

/// A turned task samples what the task as bundled does: every attempt gets its grasp and its placement
/// in the drawer, or is rejected for the same reason (resolution and sampling only, no Python).
#[test]
fn a_turned_cabinet_keeps_its_drawer_placements() {
    let tmp = tempfile::tempdir().unwrap();
    let candidates = |dir: &Path| {
        let out = knowdemo(&[
            "candidates",
            dir.to_str().unwrap(),
            "--budget",
            "4",
            "--seed",
            "9",
        ]);
        assert!(
            out.status.success(),
            "{}: {}",
            dir.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    for task in ["cup_in_drawer", "drawer_storage"] {
        let bundled = attempt_lines(&candidates(&root().join("models/tasks").join(task)));
        assert_eq!(bundled.len(), 4, "{bundled:?}");
        assert!(
            bundled.iter().any(|l| l.contains(": candidate")),
            "{task}: {bundled:?}"
        );
        for deg in [30.0, 60.0, 120.0, 150.0] {
            let dir = tmp.path().join(format!("{task}_{deg}"));
            turned_copy(task, deg, &dir);
            assert_eq!(
                attempt_lines(&candidates(&dir)),
                bundled,
                "{task} turned by {deg} deg"
            );
        }
    }
}

/// Generated on turned copies, demonstrations verify: the drawer containment, the gripper's clearance
/// after release and the drawer's closing are judged as the cabinet stands.
#[test]
fn turned_drawer_tasks_verify() {
    let tmp = tempfile::tempdir().unwrap();
    for (task, deg) in [("drawer_storage", 30.0), ("cup_in_drawer", 150.0)] {
        let dir = tmp.path().join(format!("{task}_{deg}"));
        turned_copy(task, deg, &dir);
        let out_dir = tmp.path().join(format!("{task}_{deg}_out"));
        let out = knowdemo(&[
            "generate",
            dir.to_str().unwrap(),
            "--budget",
            "3",
            "--seed",
            "5",
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{task} at {deg} deg: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
                .unwrap();
        let failures: Vec<String> = summary["outcomes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|o| o["episode"].is_null())
            .map(|o| format!("{} {}", o["failure"], o["detail"]))
            .collect();
        assert!(
            summary["verified"].as_u64().unwrap() >= 1,
            "{task} at {deg} deg: nothing verified: {failures:#?}"
        );
        assert!(
            !failures.iter().any(|f| f.contains("no_placement")
                || f.contains("gripper_clear")
                || f.contains("gripper_withdrawn")),
            "{task} at {deg} deg: {failures:#?}"
        );
    }
}
