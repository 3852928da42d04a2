//! `knowdemo track` through the real binary on a video rendered with Drake (`knowdemo_bridge.marker_video`:
//! a marker box moved 0.2 m and hidden by a board for a while, a cabinet whose drawer opens 0.2 m): the
//! written tracks pass `knowdemo check`'s track parser, follow the ground truth, leave the occlusion as a
//! gap, and give `knowdemo evidence` the box's and the drawer's motion; bad input exits 2 with nothing
//! written; `track --calibrate` recovers a rendered camera's focal length.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use knowdemo::motion::PoseTrack;

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

fn python(script: &str) -> String {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let out = Command::new(python).args(["-c", script]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Renders the demo (640x360, 15 fps, 3 s) into `dir`; returns the truth: per track, [t_s, world_from_object
/// as 16 numbers, row by row].
fn demo(dir: &Path) -> serde_json::Value {
    let script = format!(
        "import json\nfrom knowdemo_bridge import marker_video\n\
d = marker_video.demo({:?}, 640, 360, 15.0, 3.0)\n\
print(json.dumps({{k: [[t, [float(x) for x in X.reshape(-1)]] for t, X in v] for k, v in d['truth'].items()}}))\n",
        dir.to_str().unwrap()
    );
    serde_json::from_str(python(&script).trim()).unwrap()
}

/// The median position (m) and rotation (degrees) errors of a track's samples against the truth at the
/// same times.
fn median_errors(track: &PoseTrack, truth: &serde_json::Value) -> (f64, f64) {
    let (mut position, mut rotation): (Vec<f64>, Vec<f64>) = track
        .camera_from_object
        .samples()
        .iter()
        .map(|s| {
            let row = truth
                .as_array()
                .unwrap()
                .iter()
                .find(|r| (r[0].as_f64().unwrap() - s.t_s).abs() < 1e-3)
                .unwrap();
            let m: Vec<f64> = row[1]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let x = nalgebra::Matrix4::from_row_slice(&m);
            let r = nalgebra::Rotation3::from_matrix_unchecked(x.fixed_view::<3, 3>(0, 0).into());
            let p = nalgebra::Vector3::new(m[3], m[7], m[11]);
            (
                (s.pose.translation.vector - p).norm(),
                s.pose
                    .rotation
                    .angle_to(&nalgebra::UnitQuaternion::from_rotation_matrix(&r)),
            )
        })
        .unzip();
    position.sort_by(f64::total_cmp);
    rotation.sort_by(f64::total_cmp);
    (
        position[position.len() / 2],
        rotation[rotation.len() / 2].to_degrees(),
    )
}

fn track(dir: &Path, out: &Path, extra: &[&str]) -> Output {
    knowdemo()
        .arg("track")
        .arg(dir.join("demo.mp4"))
        .arg("--camera")
        .arg(dir.join("camera.json"))
        .arg("--markers")
        .arg(dir.join("markers.json"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn track_writes_checked_tracks_that_follow_the_truth_and_feed_the_evidence() {
    let dir = tempfile::tempdir().unwrap();
    let truth = demo(dir.path());
    let out: PathBuf = dir.path().join("task/motion");
    let run = track(dir.path(), &out, &[]);
    assert!(run.status.success(), "{}", text(&run));
    assert!(text(&run).contains("wrote"), "{}", text(&run));

    let box_track = PoseTrack::load(&out.join("box.json")).unwrap();
    assert_eq!(box_track.frame, "world");
    // The occlusion (1.3-1.8 s) is a gap, with no sample inside it.
    assert!(
        box_track.gaps.iter().any(|&(a, b)| a <= 1.4 && b >= 1.7),
        "{:?}",
        box_track.gaps
    );
    let samples = box_track.camera_from_object.samples();
    assert!(samples.iter().all(|s| !(1.4..1.7).contains(&s.t_s)));
    // Every visible frame has a sample: 45 frames less the occluded ones.
    let missing: usize = box_track
        .gaps
        .iter()
        .map(|&(a, b)| ((b - a) * 15.0).round() as usize + 1)
        .sum();
    assert_eq!(samples.len() + missing, 45, "{:?}", box_track.gaps);
    // The truth moves, so that an idle tracker cannot pass.
    let at = |k: usize| truth["box"][k][1].as_array().unwrap().clone();
    let (first, last) = (at(0), at(44));
    let travel = (3..12)
        .step_by(4)
        .map(|i| (first[i].as_f64().unwrap() - last[i].as_f64().unwrap()).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(travel > 0.15, "the box travels {travel} m");
    for id in ["box", "cabinet", "drawer"] {
        let t = PoseTrack::load(&out.join(format!("{id}.json"))).unwrap();
        let (position, rotation) = median_errors(&t, &truth[id]);
        assert!(
            position <= 0.005,
            "{id}: median position error {position} m"
        );
        assert!(
            rotation <= 2.0,
            "{id}: median rotation error {rotation} degrees"
        );
    }
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("box.json")).unwrap()).unwrap();
    assert!(raw["samples"][0]["reprojection_px"].as_f64().unwrap() < 2.0);

    let evidence = knowdemo()
        .args(["evidence", "--json"])
        .arg(dir.path().join("task"))
        .output()
        .unwrap();
    assert!(evidence.status.success(), "{}", text(&evidence));
    let e: serde_json::Value = serde_json::from_slice(&evidence.stdout).unwrap();
    let spans = e["relative_motion"].as_array().unwrap();
    let drawer = spans
        .iter()
        .find(|s| s["moving"] == "drawer" && s["relative_to"] == "cabinet")
        .unwrap_or_else(|| panic!("{spans:?}"));
    let d: Vec<f64> = drawer["net_translation_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let travel = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    assert!((travel - 0.2).abs() < 0.02, "drawer travel {travel} m");
    assert!(spans.iter().any(|s| s["moving"] == "box"), "{spans:?}");
}

#[test]
fn bad_track_input_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    demo(dir.path());
    let out = dir.path().join("motion");
    // The markers name a box and a cabinet; the Close Microwave scene has neither.
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/models/tasks/close_microwave/scene.json"
    );
    let run = track(dir.path(), &out, &["--scene", scene]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(
        text(&run).contains("markers.json: $.objects[0].object"),
        "{}",
        text(&run)
    );
    assert!(!out.exists());

    std::fs::write(dir.path().join("demo.mp4"), b"not a video").unwrap();
    let run = track(dir.path(), &out, &[]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(
        text(&run).contains("demo.mp4: cannot decode the video"),
        "{}",
        text(&run)
    );
    assert!(!out.exists());

    let run = track(dir.path(), &out, &["--smooth", "4"]);
    assert_eq!(run.status.code(), Some(2));
    assert!(
        text(&run).contains("--smooth must be an odd number"),
        "{}",
        text(&run)
    );
}

#[test]
fn calibrate_recovers_the_focal_length_of_a_rendered_camera() {
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("board.mp4");
    let script = format!(
        "import json\nfrom knowdemo_bridge import marker_video\n\
print(json.dumps(marker_video.checkerboard_video({:?}, 640, 360)))\n",
        video.to_str().unwrap()
    );
    let truth: serde_json::Value = serde_json::from_str(python(&script).trim()).unwrap();
    let out = dir.path().join("camera.json");
    let run = knowdemo()
        .args(["track", "--calibrate"])
        .arg(&video)
        .args(["--board", "9x6", "--square-m", "0.025", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run));
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let (fx, want) = (
        cam["intrinsics"]["fx"].as_f64().unwrap(),
        truth["intrinsics"]["fx"].as_f64().unwrap(),
    );
    assert!((fx - want).abs() / want < 0.02, "fx {fx} vs {want}");
    let bad = knowdemo()
        .args(["track", "--calibrate"])
        .arg(&video)
        .args(["--board", "9by6", "--square-m", "0.025", "--out"])
        .arg(dir.path().join("other.json"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(!dir.path().join("other.json").exists());
}
