//! `knowdemo generate` through the real binary and the real stack (planning, Drake simulation, monitors,
//! MCAP recording): the summary's interface fields and their consistency, the recorded episodes (with
//! 224x224 images at 10 Hz) against the summary and `dataset ls`/`select`, Ctrl-C keeping finished
//! episodes, and bad input refused before any work.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use knowdemo::dataset::{read_episode, read_summary};

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn episode_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir.join("episodes"))
        .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|e| e == "mcap"));
    v.sort();
    v
}

fn sum(v: &serde_json::Value) -> u64 {
    v.as_object()
        .unwrap()
        .values()
        .filter_map(|x| x.as_u64())
        .sum()
}

#[test]
fn generate_records_verified_episodes_and_a_consistent_summary() {
    let out = tempfile::tempdir().unwrap();
    let run = knowdemo()
        .args(["generate", TASK, "--budget", "3", "--seed", "3", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("verified"), "{stdout}");
    assert!(stderr.contains("3/3 attempts"), "progress: {stderr}");
    let s = summary(out.path());
    assert_eq!(s["task"], "cup_in_drawer");
    assert_eq!(s["attempts"], 3);
    for key in [
        "planned",
        "simulated",
        "verified",
        "modes",
        "failures",
        "time_s",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}: {s:#}");
    }
    let (planned, simulated, verified) = (
        s["planned"].as_u64().unwrap(),
        s["simulated"].as_u64().unwrap(),
        s["verified"].as_u64().unwrap(),
    );
    assert!(verified <= simulated && simulated <= planned && planned <= 3);
    assert!(verified >= 1, "seed 3 verifies a demonstration: {s:#}");
    assert_eq!(
        sum(&s["failures"]),
        3 - verified,
        "each attempt is verified or counted once: {s:#}"
    );
    assert_eq!(sum(&s["modes"]), verified);
    // every plan's minimum clearance is recorded, within the planner's margin and the 0.10 m cap
    for o in s["outcomes"].as_array().unwrap() {
        if o["duration_s"].is_f64() {
            let c = o["min_clearance_m"]
                .as_f64()
                .expect("min_clearance_m of a plan");
            assert!(c > 0.0 && c <= 0.10, "{o:#}");
        }
    }
    for stage in ["planning", "simulation", "total"] {
        assert!(s["time_s"][stage].as_f64().unwrap() > 0.0, "{stage}");
    }

    // the episodes: one per verified demonstration, readable, with images and the claimed mode
    let files = episode_files(out.path());
    assert_eq!(files.len() as u64, verified);
    let first = read_episode(&files[0]).unwrap();
    assert!(first.frames.len() > 20);
    let img = first.frames[0].image.as_ref().expect("RGB images recorded");
    assert_eq!((img.width, img.height), (224, 224));
    assert!(first.frames.iter().all(|f| f.image.is_some()));
    assert!((first.rate_hz - 10.0).abs() < 1e-9);
    assert!(first.frames.iter().any(|f| f.action.gripper_close));
    assert_eq!(first.labels.subtasks[0].subtask, "place_cup_in_drawer");
    let mode = read_summary(&files[0]).unwrap().mode;
    assert!(s["modes"].get(&mode).is_some(), "{mode} not in {s:#}");
    // episodes are named after their attempt: the first verified outcome's
    let first_file = files[0].file_name().unwrap().to_string_lossy().into_owned();
    let first_verified = s["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["failure"].is_null())
        .unwrap();
    assert_eq!(
        first_file,
        format!(
            "episode_{:06}.mcap",
            first_verified["attempt"].as_u64().unwrap()
        )
    );

    // dataset ls / select see the same episodes
    let ls = knowdemo()
        .args(["dataset", "ls"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(ls.status.success());
    let ls = String::from_utf8_lossy(&ls.stdout);
    assert!(ls.contains(&first_file), "{ls}");
    let select = knowdemo()
        .args(["dataset", "select"])
        .arg(out.path())
        .args(["--mode", &mode])
        .output()
        .unwrap();
    assert!(select.status.success());
    assert!(String::from_utf8_lossy(&select.stdout).contains(&first_file));

    // a second run of the same run into the dataset is refused without --resume/--append, one of
    // another run (another seed) with the differing setting named (nothing written either way)
    let again = knowdemo()
        .args(["generate", TASK, "--budget", "1", "--seed", "3", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--append"));
    let other = knowdemo()
        .args(["generate", TASK, "--budget", "1", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert_eq!(other.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&other.stderr).contains("another --seed (3; this invocation: 0)")
    );
    // the image format decides the episodes' bytes: resuming with another one is refused
    let png = knowdemo()
        .args(["generate", TASK, "--budget", "1", "--seed", "3", "--resume"])
        .args(["--image-format", "png", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert_eq!(png.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&png.stderr)
            .contains("another --image-format (the default; this invocation: png)"),
        "{}",
        String::from_utf8_lossy(&png.stderr)
    );
    assert_eq!(episode_files(out.path()).len() as u64, verified);
}

#[test]
fn ctrl_c_keeps_finished_episodes_and_writes_a_valid_summary() {
    let out = tempfile::tempdir().unwrap();
    let mut child = knowdemo()
        .args([
            "generate",
            TASK,
            "--budget",
            "12",
            "--seed",
            "3",
            "--no-images",
            "--out",
        ])
        .arg(out.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while episode_files(out.path()).is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no episode in 10 min"
        );
        if let Some(status) = child.try_wait().unwrap() {
            panic!("generate ended ({status}) before the first episode");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    let s = summary(out.path());
    assert_eq!(s["interrupted"], true);
    let attempts = s["attempts"].as_u64().unwrap();
    assert!(attempts < 12, "{s:#}");
    let files = episode_files(out.path());
    assert_eq!(files.len() as u64, s["verified"].as_u64().unwrap());
    for f in &files {
        read_summary(f).unwrap_or_else(|e| panic!("{} unreadable: {e}", f.display()));
    }
    // no partial files left behind
    let stray: Vec<_> = std::fs::read_dir(out.path().join("episodes"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| !e.file_name().to_string_lossy().ends_with(".mcap"))
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
}

#[test]
fn bad_input_is_refused_with_exit_2_before_any_work() {
    let out = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (vec!["--budget", "0"], "--budget"),
        (vec!["--speed", "2"], "--speed"),
        (vec!["--time-step", "0.5"], "--time-step"),
        (vec!["--image-size", "4"], "--image-size"),
        (vec!["--cameras", "front,side"], "unknown camera `side`"),
        (vec!["--cameras", "wrist"], "lacks `front`"),
        (vec!["--cameras", "front,front"], "listed twice"),
        (
            vec!["--cameras", "front,wrist", "--no-images"],
            "cannot go with --no-images",
        ),
    ] {
        let run = knowdemo()
            .args(["generate", TASK, "--out"])
            .arg(out.path().join("x"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(2), "{args:?}");
        assert!(
            String::from_utf8_lossy(&run.stderr).contains(needle),
            "{args:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(!out.path().join("x").exists(), "{args:?} wrote output");
    }
    let bad = tempfile::tempdir().unwrap();
    std::fs::write(bad.path().join("knowledge.json"), "{\"format\": 3").unwrap();
    let run = knowdemo()
        .args(["generate"])
        .arg(bad.path())
        .arg("--out")
        .arg(out.path().join("y"))
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("knowledge.json"));
    assert!(!out.path().join("y").exists());
}

/// At the Panda's full speed the cup slips out of the grasp in simulation: `--record-failed` keeps the
/// rollout up to a second past the frame the slip went beyond its limits, not the whole simulation.
#[test]
fn a_recorded_failed_rollout_ends_at_the_failed_predicate() {
    let out = tempfile::tempdir().unwrap();
    let run = knowdemo()
        .args([
            "generate",
            TASK,
            "--budget",
            "1",
            "--seed",
            "61",
            "--speed",
            "1",
            "--transit-speed",
            "1",
            "--time-step",
            "0.01",
            "--no-images",
            "--jobs",
            "1",
            "--record-failed",
            "--out",
        ])
        .arg(out.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    let s = summary(out.path());
    let o = &s["outcomes"][0];
    assert_eq!(o["failure"], "verify:place_cup_in_drawer/grasp_held", "{o}");
    let detail = o["detail"].as_str().unwrap();
    let beyond: f64 = detail
        .split("beyond them from t = ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("the slip says when it went past its limits: {detail}"));
    let failed = read_episode(&out.path().join("failed/attempt_000000.mcap")).unwrap();
    let end = failed.frames.last().unwrap().time_s;
    let sim_time = o["sim_time_s"].as_f64().unwrap();
    assert!(
        (end - (beyond + 1.0)).abs() <= 0.1 + 0.005,
        "the rollout ends 1 s after the slip at {beyond} s: {end} s"
    );
    assert!(
        end + 0.5 < sim_time,
        "cut before the end of the simulation ({sim_time} s): {end} s"
    );
}

/// The wrist camera's pose in each `/tf` message of frame id `wrist`, by log time.
fn wrist_transforms(bytes: &[u8]) -> Vec<(u64, nalgebra::Isometry3<f64>)> {
    let mut out = Vec::new();
    for message in mcap::MessageStream::new(bytes).unwrap() {
        let message = message.unwrap();
        if message.channel.topic != "/tf" {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
        if v["child_frame_id"] != "wrist" {
            continue;
        }
        assert_eq!(v["parent_frame_id"], "world");
        let t = &v["translation"];
        let r = &v["rotation"];
        let f = |x: &serde_json::Value| x.as_f64().unwrap();
        let pose = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(f(&t["x"]), f(&t["y"]), f(&t["z"])),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f(&r["w"]),
                f(&r["x"]),
                f(&r["y"]),
                f(&r["z"]),
            )),
        );
        out.push((message.log_time, pose));
    }
    out
}

#[test]
fn the_wrist_camera_is_recorded_beside_the_fixed_one_and_follows_the_tcp() {
    let out = tempfile::tempdir().unwrap();
    let run = knowdemo()
        .args([
            "generate",
            TASK,
            "--budget",
            "1",
            "--seed",
            "3",
            "--cameras",
            "front,wrist",
        ])
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let files = episode_files(out.path());
    assert_eq!(files.len(), 1, "seed 3's first attempt verifies");
    let path = &files[0];
    let episode_summary = read_summary(path).unwrap();
    let episode = read_episode(path).unwrap();
    let n = episode.frames.len() as u64;
    for topic in [
        "/camera/image",
        "/camera/calibration",
        "/wrist/image",
        "/wrist/calibration",
    ] {
        assert_eq!(
            episode_summary.message_counts.get(topic),
            Some(&n),
            "{topic}"
        );
    }
    let wrist = episode.wrist_camera.clone().expect("a wrist camera");
    assert_eq!(wrist, knowdemo::dataset::WristCamera::panda(224));
    assert_eq!(wrist.frame_id, "wrist");
    // Both cameras' images on every frame, 224x224; the wrist camera sees another view than the fixed
    // one, and its view changes as the hand moves.
    let mut wrist_changes = 0;
    let mut previous: Option<&knowdemo::dataset::RgbImage> = None;
    for frame in &episode.frames {
        let front = frame.image.as_ref().expect("a front image");
        let image = frame.wrist_image.as_ref().expect("a wrist image");
        assert_eq!((image.width, image.height), (224, 224));
        assert_ne!(image.data, front.data);
        if previous.is_some_and(|p| p.data != image.data) {
            wrist_changes += 1;
        }
        previous = Some(image);
        // The wrist frame is not taken for an object.
        assert!(!frame.world_from_objects.contains_key("wrist"));
    }
    assert!(
        wrist_changes > episode.frames.len() / 2,
        "{wrist_changes} changes"
    );
    // One `world -> wrist` transform per frame: world_from_tcp * tcp_from_camera of that frame.
    let transforms = wrist_transforms(&std::fs::read(path).unwrap());
    assert_eq!(transforms.len(), episode.frames.len());
    let t0 = transforms[0].1.translation.vector;
    let mut moved_m: f64 = 0.0;
    for ((t_ns, pose), frame) in transforms.iter().zip(&episode.frames) {
        assert!((*t_ns as f64 * 1e-9 - frame.time_s).abs() < 1e-9);
        let expected = frame.world_from_tcp * wrist.tcp_from_camera;
        let error_m = (pose.translation.vector - expected.translation.vector).norm();
        assert!(error_m < 1e-6, "{error_m} m at {} s", frame.time_s);
        assert!(pose.rotation.angle_to(&expected.rotation) < 1e-6);
        // The camera stays 7.1 cm from the TCP (its mount) wherever the hand goes.
        let to_tcp = (pose.translation.vector - frame.world_from_tcp.translation.vector).norm();
        assert!((to_tcp - 0.05 * 2f64.sqrt()).abs() < 1e-6, "{to_tcp}");
        moved_m = moved_m.max((pose.translation.vector - t0).norm());
    }
    assert!(moved_m > 0.1, "the wrist camera moved only {moved_m} m");
    // The fixed camera's calibration is the episode's camera; the wrist camera's at frame k is its pose
    // at that frame's TCP pose.
    let bytes = std::fs::read(path).unwrap();
    let mut calibrations = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        if message.channel.topic == "/wrist/calibration" {
            let v: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            assert_eq!(v["frame_id"], "wrist");
            assert_eq!(v["width"], 224);
            let fx = v["K"][0].as_f64().unwrap();
            assert!((fx - wrist.intrinsics.fx).abs() < 1e-9);
            calibrations += 1;
        }
    }
    assert_eq!(calibrations, episode.frames.len());
    // `dataset ls` names both cameras.
    let ls = knowdemo()
        .args(["dataset", "ls"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(ls.status.success());
    let ls = String::from_utf8_lossy(&ls.stdout);
    assert!(
        ls.lines().nth(1).is_some_and(|l| l.contains("front,wrist")),
        "{ls}"
    );
}
