//! `knowdemo complete` through the real binary: a task folder holding only the references and goals (the
//! bundled Drawer Storage with its variations removed) completes to knowledge that passes `knowdemo check`
//! and holds the closure alternatives; `--explain` lists admitted and rejected candidates with their
//! rules; `--out` writes the file; bad task folders exit 2 with nothing written.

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

/// Copies the bundled task `name` into `dir`: the knowledge (its variations removed when `strip`), the
/// motion tracks, and the scene with its asset and robot paths made absolute.
fn copy_task(name: &str, dir: &Path, strip: bool) {
    let src = root().join("models/tasks").join(name);
    let mut k: Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("knowledge.json")).unwrap())
            .unwrap();
    if strip {
        k["variations"] =
            serde_json::json!({"contacts": [], "order_freedom": [], "entity_choice": []});
    }
    std::fs::write(
        dir.join("knowledge.json"),
        serde_json::to_string_pretty(&k).unwrap(),
    )
    .unwrap();
    let mut scene: Value =
        serde_json::from_str(&std::fs::read_to_string(src.join("scene.json")).unwrap()).unwrap();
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

#[test]
fn complete_derives_the_closure_alternatives_from_the_references_and_explains_them() {
    let tmp = tempfile::tempdir().unwrap();
    let task = tmp.path().join("drawer_storage");
    std::fs::create_dir(&task).unwrap();
    copy_task("drawer_storage", &task, true);
    let out = knowdemo(&["complete", task.to_str().unwrap(), "--explain"]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    // stdout is the completed knowledge alone; it passes `knowdemo check` in the task folder.
    let k: Value = serde_json::from_str(&stdout).expect("stdout is JSON");
    let closing: Vec<String> = k["variations"]["contacts"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| v["subtask"] == "close_drawer")
        .flat_map(|v| v["alternatives"].as_array().unwrap().clone())
        .map(|a| {
            format!(
                "{}/{}",
                a["part"].as_str().unwrap(),
                a["mode"].as_str().unwrap()
            )
        })
        .collect();
    assert!(
        closing.contains(&"handle/grasped_articulation".to_string()),
        "{closing:?}"
    );
    assert!(
        closing.contains(&"front_panel/surface_push".to_string()),
        "{closing:?}"
    );
    assert!(
        closing.contains(&"handle/surface_push".to_string()),
        "{closing:?}"
    );
    std::fs::write(task.join("knowledge.json"), &stdout).unwrap();
    let check = knowdemo(&["check", task.to_str().unwrap()]);
    assert_eq!(check.status.code(), Some(0), "{}", text(&check.stderr));
    // The report (stderr) lists admitted candidates and rejected ones with their rules.
    assert!(
        stderr.contains("close_drawer.drawer front_panel/surface_push: admitted"),
        "{stderr}"
    );
    assert!(
        stderr.contains("open_drawer.drawer front_panel/surface_push: rejected  [push direction]"),
        "{stderr}"
    );
    assert!(
        stderr.contains("close_drawer.drawer handle/surface_push: admitted"),
        "{stderr}"
    );
    assert!(stderr.contains("[precedence]"), "{stderr}");

    // Completing the completed knowledge adds nothing.
    let file = tmp.path().join("again.json");
    let out = knowdemo(&[
        "complete",
        task.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
        "--explain",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("0 entries added"),
        "{}",
        text(&out.stdout)
    );
    let again: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(again, k);
}

#[test]
fn complete_refuses_bad_task_folders_with_exit_2_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("out.json");
    let f = file.to_str().unwrap();

    let out = knowdemo(&["complete", "tests/data/no_such_task", "--out", f]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("no_such_task"),
        "{}",
        text(&out.stderr)
    );

    // A knowledge with a bad field: the error names the file and the field.
    let task = tmp.path().join("bad");
    std::fs::create_dir(&task).unwrap();
    copy_task("two_fruit_placement", &task, false);
    let path = task.join("knowledge.json");
    let mut k: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    k["subtasks"][0]["action"]["type"] = Value::String("teleport".into());
    std::fs::write(&path, serde_json::to_string_pretty(&k).unwrap()).unwrap();
    let out = knowdemo(&["complete", task.to_str().unwrap(), "--out", f]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("knowledge.json"), "{stderr}");
    assert!(stderr.contains("subtasks[0].action.type"), "{stderr}");

    // A scene that lacks what the knowledge refers to.
    copy_task("two_fruit_placement", &task, false);
    let scene_path = task.join("scene.json");
    let mut scene: Value =
        serde_json::from_str(&std::fs::read_to_string(&scene_path).unwrap()).unwrap();
    scene["entities"]
        .as_array_mut()
        .unwrap()
        .retain(|e| e["type"] != "plate");
    std::fs::write(&scene_path, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
    let out = knowdemo(&["complete", task.to_str().unwrap(), "--out", f]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("plate"), "{stderr}");
    assert!(!file.exists(), "nothing is written on bad input");
}
