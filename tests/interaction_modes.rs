//! The two interactions beyond the paper's, through the real binary and the real stack (planning, Drake
//! simulation, monitors, label verification): Drawer Storage closed by a push with the closed hand on the
//! drawer's handle, and Close Microwave's door grasped by its handle and swung shut. Each task folder is
//! the bundled one with the closure's variation narrowed to the new interaction (attempt 0 runs the first
//! alternative); `knowdemo complete` admits both interactions from the references alone.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn knowdemo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the knowdemo binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Copies the bundled task `name` into `dir` with the scene's asset and robot paths made absolute; the
/// knowledge passes through `edit`.
fn copy_task(name: &str, dir: &Path, edit: impl FnOnce(&mut Value)) {
    let src = root().join("models/tasks").join(name);
    let mut k = read_json(&src.join("knowledge.json"));
    edit(&mut k);
    std::fs::write(
        dir.join("knowledge.json"),
        serde_json::to_string_pretty(&k).unwrap(),
    )
    .unwrap();
    let mut scene = read_json(&src.join("scene.json"));
    let abs = |v: &mut Value| {
        if let Some(p) = v.as_str() {
            *v = Value::String(src.join(p).to_string_lossy().into_owned());
        }
    };
    abs(&mut scene["robot"]["urdf"]);
    if scene["camera"]["background"].is_string() {
        abs(&mut scene["camera"]["background"]);
    }
    for e in scene["entities"].as_array_mut().unwrap() {
        abs(&mut e["asset"]);
    }
    std::fs::write(
        dir.join("scene.json"),
        serde_json::to_string_pretty(&scene).unwrap(),
    )
    .unwrap();
    std::fs::create_dir_all(dir.join("motion")).unwrap();
    for f in std::fs::read_dir(src.join("motion")).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, dir.join("motion").join(f.file_name().unwrap())).unwrap();
    }
}

/// The closure variation of `subtask` narrowed to the single alternative `alternative`.
fn narrowed(subtask: &'static str, alternative: Value) -> impl FnOnce(&mut Value) {
    move |k: &mut Value| {
        let contacts = k["variations"]["contacts"].as_array_mut().unwrap();
        let v = contacts
            .iter_mut()
            .find(|v| v["subtask"] == subtask)
            .expect("the closure has a contact variation");
        v["alternatives"] = Value::Array(vec![alternative]);
    }
}

/// Generates one attempt (no images) of the task in `task` and returns the summary and the index lines.
fn generate_one(task: &Path, out: &Path) -> (Value, Vec<Value>) {
    let run = knowdemo(&[
        "generate",
        task.to_str().unwrap(),
        "--budget",
        "1",
        "--seed",
        "5",
        "--no-images",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
    let summary = read_json(&out.join("summary.json"));
    let index: Vec<Value> = std::fs::read_to_string(out.join("index.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (summary, index)
}

fn label<'a>(episode: &'a Value, subtask: &str) -> &'a Value {
    episode["labels"]["subtasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["subtask"] == subtask)
        .expect("the subtask is labelled")
}

#[test]
fn a_drawer_closed_by_pushing_its_handle_verifies_with_its_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let task = tmp.path().join("drawer_storage");
    std::fs::create_dir(&task).unwrap();
    copy_task(
        "drawer_storage",
        &task,
        narrowed(
            "close_drawer",
            serde_json::json!({
                "part": "handle",
                "mode": "surface_push",
                "provenance": { "kind": "deduction", "rationale": "a push on the handle's outer face closes the drawer" }
            }),
        ),
    );
    let (summary, index) = generate_one(&task, &tmp.path().join("out"));
    assert_eq!(summary["verified"], 1, "{summary:#}");
    let episode = index.first().expect("one verified episode");
    assert_eq!(
        episode["mode"].as_str().unwrap().split(',').next(),
        Some("close_drawer:handle:surface_push"),
        "{episode:#}"
    );
    // The closure's labels (verified against the rollout's contacts: the handle's collision pieces
    // touched, no force grasp while touching them) say a push on the handle, distinct from the grasp.
    let close = label(episode, "close_drawer");
    assert_eq!(close["contact_part"], "handle");
    assert_eq!(close["interaction_mode"], "surface_push");
    assert!(close["grasp_strategy"].is_null(), "{close:#}");
    let open = label(episode, "open_drawer");
    assert_eq!(open["interaction_mode"], "grasped_articulation");
}

#[test]
fn a_microwave_door_grasped_and_swung_shut_verifies() {
    let tmp = tempfile::tempdir().unwrap();
    let task = tmp.path().join("close_microwave");
    std::fs::create_dir(&task).unwrap();
    copy_task(
        "close_microwave",
        &task,
        narrowed(
            "close_door",
            serde_json::json!({
                "part": "handle",
                "mode": "grasped_articulation",
                "strategy": "handle",
                "provenance": { "kind": "deduction", "rationale": "the grasped handle swings the door shut" }
            }),
        ),
    );
    let (summary, index) = generate_one(&task, &tmp.path().join("out"));
    // Verified: the door closed, the gripper withdrew, and the handle was held while the door turned
    // (the handle's link moving less than the slip limits relative to the hand).
    assert_eq!(summary["verified"], 1, "{summary:#}");
    let episode = index.first().expect("one verified episode");
    assert_eq!(
        episode["mode"],
        "close_door:handle:grasped_articulation:handle|close_door"
    );
    let close = label(episode, "close_door");
    assert_eq!(close["contact_part"], "handle");
    assert_eq!(close["interaction_mode"], "grasped_articulation");
    assert_eq!(close["grasp_strategy"], "handle");
}

#[test]
fn complete_admits_the_handle_push_and_the_swing_from_the_references() {
    let tmp = tempfile::tempdir().unwrap();
    let strip = |k: &mut Value| {
        k["variations"] =
            serde_json::json!({"contacts": [], "order_freedom": [], "entity_choice": []});
    };
    for (name, subtask, wanted) in [
        ("drawer_storage", "close_drawer", "handle/surface_push"),
        (
            "close_microwave",
            "close_door",
            "handle/grasped_articulation",
        ),
    ] {
        let task = tmp.path().join(name);
        std::fs::create_dir(&task).unwrap();
        copy_task(name, &task, strip);
        let out = knowdemo(&["complete", task.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        let k: Value = serde_json::from_slice(&out.stdout).unwrap();
        let found: Vec<String> = k["variations"]["contacts"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|v| v["subtask"] == subtask)
            .flat_map(|v| v["alternatives"].as_array().unwrap().clone())
            .map(|a| {
                format!(
                    "{}/{}",
                    a["part"].as_str().unwrap(),
                    a["mode"].as_str().unwrap()
                )
            })
            .collect();
        assert!(found.contains(&wanted.to_string()), "{name}: {found:?}");
    }
}
