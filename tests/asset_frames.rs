//! User assets are used as their URDF says, on Cup-in-Drawer (pure Rust, candidate generation only): a cup
//! exported in millimetres (every mesh's vertices x 1000, `<mesh scale="0.001 0.001 0.001">`) gives the
//! bundled metre cup's candidates (grasps, placements, waypoints); one whose visual mesh file is offset and
//! placed back by a `<visual><origin>` gives the grasp sampler the same mesh; an orange scaled wider than
//! the gripper opens gets no grasp.

use std::path::{Path, PathBuf};

use knowdemo::attempt::{generate_candidates, CandidateConfig, Outcome};
use knowdemo::knowledge::Knowledge;
use knowdemo::scene::SceneIndex;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Rewrites the `v x y z` records of an OBJ file with `f` applied to each vertex.
fn map_obj(from: &Path, to: &Path, f: impl Fn([f64; 3]) -> [f64; 3]) {
    let text = std::fs::read_to_string(from).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if it.next() == Some("v") {
            let v: Vec<f64> = it.take(3).map(|x| x.parse().unwrap()).collect();
            let [x, y, z] = f([v[0], v[1], v[2]]);
            out.push_str(&format!("v {x:?} {y:?} {z:?}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    std::fs::write(to, out).unwrap();
}

/// A copy of the bundled cup asset in `dir`: meshes through `visual`/`collision`, URDF through `urdf`.
fn cup_variant(
    dir: &Path,
    visual: impl Fn([f64; 3]) -> [f64; 3],
    collision: impl Fn([f64; 3]) -> [f64; 3],
    urdf: impl Fn(String) -> String,
) -> PathBuf {
    variant("cup", dir, visual, collision, urdf)
}

/// A copy of the bundled asset `name` in `dir`: meshes through `visual`/`collision`, URDF through `urdf`.
fn variant(
    name: &str,
    dir: &Path,
    visual: impl Fn([f64; 3]) -> [f64; 3],
    collision: impl Fn([f64; 3]) -> [f64; 3],
    urdf: impl Fn(String) -> String,
) -> PathBuf {
    let bundled = root().join("models/assets").join(name);
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    for e in std::fs::read_dir(bundled.join("meshes")).unwrap() {
        let p = e.unwrap().path();
        let to = dir.join("meshes").join(p.file_name().unwrap());
        if p.to_string_lossy().contains("visual") {
            map_obj(&p, &to, &visual);
        } else {
            map_obj(&p, &to, &collision);
        }
    }
    let (parts, file) = (format!("{name}.parts.json"), format!("{name}.urdf"));
    std::fs::copy(bundled.join(&parts), dir.join(&parts)).unwrap();
    let text = std::fs::read_to_string(bundled.join(&file)).unwrap();
    std::fs::write(dir.join(&file), urdf(text)).unwrap();
    dir.join(file)
}

/// Cup-in-Drawer's scene with the cup's asset replaced, written into `dir`.
fn scene_with_cup(dir: &Path, cup: &Path) -> SceneIndex {
    scene_with("cup_in_drawer", "cup", dir, cup)
}

/// A bundled task's scene with `entity`'s asset replaced, written into `dir`.
fn scene_with(task: &str, entity: &str, dir: &Path, asset_file: &Path) -> SceneIndex {
    let task = root().join("models/tasks").join(task);
    let mut scene: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(task.join("scene.json")).unwrap()).unwrap();
    for e in scene["entities"].as_array_mut().unwrap() {
        let asset = if e["id"] == entity {
            asset_file.to_path_buf()
        } else {
            std::fs::canonicalize(task.join(e["asset"].as_str().unwrap())).unwrap()
        };
        e["asset"] = asset.to_string_lossy().into_owned().into();
    }
    if let Some(b) = scene["camera"]["background"].as_str() {
        let b = std::fs::canonicalize(task.join(b)).unwrap();
        scene["camera"]["background"] = b.to_string_lossy().into_owned().into();
    }
    std::fs::create_dir_all(dir).unwrap();
    let file = dir.join("scene.json");
    std::fs::write(&file, serde_json::to_string(&scene).unwrap()).unwrap();
    SceneIndex::load(&file).unwrap()
}

/// Every number of the candidates' plan steps and the rejection codes, in attempt order.
fn candidates(index: &SceneIndex) -> (Vec<f64>, Vec<String>) {
    let knowledge =
        Knowledge::load(&root().join("models/tasks/cup_in_drawer/knowledge.json")).unwrap();
    let config = CandidateConfig {
        first: 0,
        budget: 6,
        seed: 4,
        guidance: true,
        reference_only: false,
    };
    let run = generate_candidates(&knowledge, index, &config).unwrap();
    let mut numbers = Vec::new();
    let mut kinds = Vec::new();
    for a in &run.attempts {
        match &a.outcome {
            Outcome::Candidate(c) => {
                kinds.push("candidate".to_string());
                collect(
                    &serde_json::to_value(&c.request.steps).unwrap(),
                    &mut numbers,
                );
            }
            Outcome::Rejected(r) => kinds.push(r.code().to_string()),
        }
    }
    (numbers, kinds)
}

fn collect(v: &serde_json::Value, out: &mut Vec<f64>) {
    match v {
        serde_json::Value::Number(n) => out.push(n.as_f64().unwrap()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| collect(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| collect(x, out)),
        _ => {}
    }
}

fn assert_same(name: &str, a: &(Vec<f64>, Vec<String>), b: &(Vec<f64>, Vec<String>)) {
    assert_eq!(a.1, b.1, "{name}: the same attempts become candidates");
    assert!(a.1.iter().any(|k| k == "candidate"), "{name}: {:?}", a.1);
    assert_eq!(a.0.len(), b.0.len(), "{name}: the same steps");
    for (k, (x, y)) in a.0.iter().zip(&b.0).enumerate() {
        assert!((x - y).abs() <= 1e-6, "{name}: number {k}: {x} vs {y}");
    }
}

#[test]
fn millimetre_and_offset_assets_give_the_metre_assets_candidates() {
    let tmp = tempfile::tempdir().unwrap();
    let metres = scene_with_cup(
        &tmp.path().join("metres"),
        &root().join("models/assets/cup/cup.urdf"),
    );
    let reference = candidates(&metres);

    let mm = |[x, y, z]: [f64; 3]| [x * 1000.0, y * 1000.0, z * 1000.0];
    let cup_mm = cup_variant(&tmp.path().join("cup_mm"), mm, mm, |u| {
        u.replace(
            "<mesh filename=",
            "<mesh scale=\"0.001 0.001 0.001\" filename=",
        )
    });
    assert_same(
        "millimetres",
        &reference,
        &candidates(&scene_with_cup(&tmp.path().join("mm"), &cup_mm)),
    );

    let cup_offset = cup_variant(
        &tmp.path().join("cup_offset"),
        |[x, y, z]| [x + 0.1, y - 0.05, z + 0.02],
        |p| p,
        |u| {
            u.replace(
                "<visual name=\"cup_visual_0\">",
                "<visual name=\"cup_visual_0\"><origin xyz=\"-0.1 0.05 -0.02\"/>",
            )
        },
    );
    // The grasp sampler's input is the root link's visual mesh in the link frame; moved back by its
    // origin it is the metre asset's mesh up to rounding (the sampler breaks the ties of this symmetric
    // cup by the last bit, so equal inputs are checked here rather than equal draws).
    let offset = scene_with_cup(&tmp.path().join("offset"), &cup_offset);
    let mesh = |index: &SceneIndex| {
        let cup = index.entity("cup").unwrap();
        cup.asset.links[&cup.asset.root_link].visual_mesh().unwrap()
    };
    let (a, b) = (mesh(&metres), mesh(&offset));
    assert_eq!(a.triangles, b.triangles);
    assert_eq!(a.vertices.len(), b.vertices.len());
    for (p, q) in a.vertices.iter().zip(&b.vertices) {
        assert!((p - q).norm() < 1e-12, "{p} vs {q}");
    }
    let raw = knowdemo::geometry::TriMesh::load_obj(
        &tmp.path().join("cup_offset/meshes/cup_visual_0.obj"),
    )
    .unwrap();
    assert!(
        (raw.vertices[0] - a.vertices[0]).norm() > 0.1,
        "the file itself is offset"
    );
}

#[test]
fn an_orange_scaled_wider_than_the_gripper_gets_no_grasp() {
    let tmp = tempfile::tempdir().unwrap();
    let knowledge =
        Knowledge::load(&root().join("models/tasks/two_fruit_placement/knowledge.json")).unwrap();
    let config = CandidateConfig {
        first: 0,
        budget: 8,
        seed: 4,
        guidance: true,
        reference_only: false,
    };
    let same = |p: [f64; 3]| p;
    let mut grasped = Vec::new();
    for scale in ["1 1 1", "1.6 1.6 1.6"] {
        let orange = variant("orange", &tmp.path().join(scale), same, same, |u| {
            u.replace(
                "<mesh filename=",
                &format!("<mesh scale=\"{scale}\" filename="),
            )
        });
        let index = scene_with(
            "two_fruit_placement",
            "orange",
            &tmp.path().join(format!("scene {scale}")),
            &orange,
        );
        let run = generate_candidates(&knowledge, &index, &config).unwrap();
        grasped.push(
            run.attempts
                .iter()
                .filter(|a| matches!(a.outcome, Outcome::Candidate(_)))
                .count(),
        );
    }
    // The bundled orange (about 7 cm) is grasped; 1.6 times as large (about 11 cm) it no longer fits the
    // Panda's 8 cm opening.
    assert!(grasped[0] > 0, "{grasped:?}");
    assert_eq!(grasped[1], 0, "{grasped:?}");
}
