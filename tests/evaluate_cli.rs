//! `knowdemo evaluate` through the real binary and the real stack: a small Cup-in-Drawer dataset generated
//! once (`generate --budget 3 --no-images`), replayed from each episode's own initial state (every verified
//! demonstration succeeds), a corrupted copy failing with the right subtask and predicate, a loopback
//! openpi-protocol server (python_bridge/tests/openpi_server.py on 127.0.0.1) serving the same actions and
//! receiving the documented observation, and policies that fail (unreachable, wrong shape, NaN, a server
//! that stops mid-episode) failing their episode with that reason while the run goes on.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use knowdemo::dataset::{read_episode, DatasetWriter};
use knowdemo::evaluate::replay::actions;
use knowdemo::validate::closed_loop::ActionSpace;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/cup_in_drawer");
const SEED: &str = "3";

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn ok(run: &Output) -> String {
    let stdout = String::from_utf8_lossy(&run.stdout).to_string();
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    stdout
}

/// The generated dataset and the replay evaluation of it, made once for every test.
struct Fixture {
    _dir: tempfile::TempDir,
    data: PathBuf,
    replay: serde_json::Value,
    replay_out: PathBuf,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        ok(&knowdemo()
            .args([
                "generate",
                TASK,
                "--budget",
                "3",
                "--seed",
                SEED,
                "--no-images",
            ])
            .args(["--jobs", "1", "--out"])
            .arg(&data)
            .output()
            .unwrap());
        let replay_out = dir.path().join("replay");
        let stdout = ok(&evaluate(
            &format!("replay:{}", data.display()),
            &replay_out,
            3,
        ));
        assert!(stdout.contains("success"), "{stdout}");
        Fixture {
            replay: json(&replay_out.join("summary.json")),
            _dir: dir,
            data,
            replay_out,
        }
    })
}

fn evaluate(policy: &str, out: &Path, episodes: usize) -> Output {
    knowdemo()
        .args(["evaluate", TASK, "--policy", policy, "--seed", SEED])
        .args(["--episodes", &episodes.to_string(), "--no-images", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

fn verified(data: &Path) -> u64 {
    json(&data.join("summary.json"))["verified"]
        .as_u64()
        .unwrap()
}

#[test]
fn replay_succeeds_on_every_verified_episode_from_its_own_initial_state() {
    let f = fixture();
    let s = &f.replay;
    let verified = verified(&f.data);
    assert!(verified >= 1, "seed 3 verifies a demonstration");
    assert_eq!(s["episodes"], 3);
    assert_eq!(s["succeeded"].as_u64().unwrap(), verified, "{s:#}");
    for r in s["results"].as_array().unwrap() {
        let attempt = r["attempt"].as_u64().unwrap();
        let recorded = f
            .data
            .join(format!("episodes/episode_{attempt:06}.mcap"))
            .exists();
        assert_eq!(r["success"], recorded, "attempt {attempt}: {r:#}");
        if recorded {
            assert!(r["failure"].is_null());
            assert!(r["time_to_success_s"].as_f64().unwrap() > 1.0);
            assert_eq!(r["predicates"]["final_goal/contained"], true, "{r:#}");
            assert_eq!(r["predicates"]["place_cup_in_drawer/grasp_held"], true);
            // recorded like a generated episode
            let file = f.replay_out.join(r["file"].as_str().unwrap());
            let episode = read_episode(&file).unwrap();
            assert!(episode.frames.len() > 20);
        } else {
            assert_eq!(r["failure"], "policy:replay:no_episode", "{r:#}");
        }
    }
    assert_eq!(
        s["subtasks"]["final_goal"]["held"].as_u64().unwrap(),
        verified
    );
    assert!(s["real_time_factor"].as_f64().unwrap() > 0.0);
    // end-effector increments replayed through the IK succeed as well
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eef");
    ok(&knowdemo()
        .args(["evaluate", TASK, "--policy"])
        .arg(format!("replay:{}", f.data.display()))
        .args(["--seed", SEED, "--episodes", "3", "--no-images"])
        .args(["--action", "eef-delta", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let eef = json(&out.join("summary.json"));
    assert_eq!(eef["succeeded"].as_u64().unwrap(), verified, "{eef:#}");
    assert_eq!(eef["action"], "eef_delta");
    // `dataset ls` reads the evaluation's episodes
    let ls = ok(&knowdemo()
        .args(["dataset", "ls"])
        .arg(&f.replay_out)
        .output()
        .unwrap());
    assert!(ls.contains("episode_"), "{ls}");
}

#[test]
fn a_replay_that_never_closes_the_gripper_fails_the_grasp_of_its_subtask_and_one_of_another_state_is_refused(
) {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let corrupt = dir.path().join("corrupt");
    let mut writer = DatasetWriter::open(&corrupt).unwrap();
    let (attempt, mut episode) = first_recorded(&f.data);
    for frame in &mut episode.frames {
        frame.action.gripper_close = false;
    }
    writer.add_attempt(attempt as u64, &episode).unwrap();
    // the intact episode filed under another evaluated attempt: its initial state is not this one's
    let other = f.replay["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["attempt"].as_u64().unwrap() as usize)
        .find(|a| *a != attempt)
        .unwrap();
    let (_, intact) = first_recorded(&f.data);
    writer.add_attempt(other as u64, &intact).unwrap();
    std::fs::copy(f.data.join("run.json"), corrupt.join("run.json")).unwrap();
    let out = dir.path().join("eval");
    ok(&evaluate(&format!("replay:{}", corrupt.display()), &out, 3));
    let s = json(&out.join("summary.json"));
    let r = s["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["attempt"] == attempt)
        .unwrap();
    assert_eq!(r["success"], false);
    assert_eq!(
        r["failure"], "verify:place_cup_in_drawer/grasp_held",
        "{r:#}"
    );
    assert_eq!(r["predicates"]["final_goal/contained"], false, "{r:#}");
    let r = s["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["attempt"] == other)
        .unwrap();
    assert_eq!(r["failure"], "policy:replay:other_state", "{r:#}");
}

fn first_recorded(data: &Path) -> (usize, knowdemo::dataset::Episode) {
    let mut files: Vec<_> = std::fs::read_dir(data.join("episodes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    let file = &files[0];
    let name = file.file_stem().unwrap().to_string_lossy().to_string();
    let attempt: usize = name.trim_start_matches("episode_").parse().unwrap();
    (attempt, read_episode(file).unwrap())
}

/// The test server (python_bridge/tests/openpi_server.py), killed when dropped.
struct Server {
    child: Child,
    port: u16,
    log: PathBuf,
}

impl Server {
    fn start(dir: &Path, streams: &serde_json::Value, behaviours: &str) -> Server {
        let streams_file = dir.join("streams.json");
        std::fs::write(&streams_file, streams.to_string()).unwrap();
        let (log, port_file) = (dir.join("observations.jsonl"), dir.join("port"));
        let child = Command::new(Path::new(ROOT).join(".venv/bin/python"))
            .arg(Path::new(ROOT).join("python_bridge/tests/openpi_server.py"))
            .arg("--streams")
            .arg(&streams_file)
            .arg("--log")
            .arg(&log)
            .arg("--port-file")
            .arg(&port_file)
            .args(["--behaviours", behaviours])
            .env("PYTHONPATH", Path::new(ROOT).join("python_bridge"))
            .spawn()
            .unwrap();
        let start = Instant::now();
        let port = loop {
            if let Ok(text) = std::fs::read_to_string(&port_file) {
                break text.trim().parse().unwrap();
            }
            assert!(start.elapsed() < Duration::from_secs(60), "no server");
            std::thread::sleep(Duration::from_millis(50));
        };
        Server { child, port, log }
    }

    fn uri(&self) -> String {
        format!("ws://127.0.0.1:{}", self.port)
    }

    fn observations(&self) -> Vec<serde_json::Value> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The replay actions of each episode the replay evaluation ran, in its order (empty without one).
fn replay_streams(f: &Fixture) -> serde_json::Value {
    let streams: Vec<Vec<Vec<f64>>> = f.replay["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let attempt = r["attempt"].as_u64().unwrap();
            let file = f.data.join(format!("episodes/episode_{attempt:06}.mcap"));
            if file.exists() {
                actions(&read_episode(&file).unwrap(), ActionSpace::JointPosition)
            } else {
                Vec::new()
            }
        })
        .collect();
    serde_json::json!(streams)
}

#[test]
fn an_openpi_server_gets_the_documented_observation_and_drives_the_episodes() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &replay_streams(f), "replay");
    let out = dir.path().join("eval");
    let run = knowdemo()
        .args(["evaluate", TASK, "--policy", &server.uri(), "--seed", SEED])
        .args([
            "--episodes",
            "3",
            "--image-size",
            "32",
            "--max-steps",
            "300",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    ok(&run);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["succeeded"], f.replay["succeeded"], "{s:#}");
    let seen = server.observations();
    assert!(!seen.is_empty());
    let instruction = "Put the cup from the top of the cabinet into the open drawer.";
    for obs in &seen {
        assert_eq!(
            obs["keys"],
            serde_json::json!([
                "observation/environment_state",
                "observation/image",
                "observation/state",
                "prompt"
            ]),
        );
        // cup, can_1, box_1: position and quaternion each; then the cabinet's drawer joint
        assert_eq!(
            obs["shapes"]["observation/environment_state"],
            serde_json::json!([22])
        );
        assert_eq!(obs["shapes"]["observation/state"], serde_json::json!([8]));
        assert_eq!(obs["dtypes"]["observation/state"], "float32");
        assert_eq!(
            obs["shapes"]["observation/image"],
            serde_json::json!([32, 32, 3])
        );
        assert_eq!(obs["dtypes"]["observation/image"], "uint8");
        assert_eq!(obs["prompt"], instruction);
    }
    // one connection per episode, the first observation at x0 with the gripper open
    let connections: Vec<u64> = seen
        .iter()
        .map(|o| o["connection"].as_u64().unwrap())
        .collect();
    assert_eq!(connections.iter().max(), Some(&2));
    let width = seen[0]["state"][7].as_f64().unwrap();
    assert!((width - 0.08).abs() < 1e-3, "{width}");
}

#[test]
fn with_the_wrist_camera_the_server_also_gets_the_wrist_image_and_the_episode_records_it() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &replay_streams(f), "replay");
    let out = dir.path().join("eval");
    let run = knowdemo()
        .args(["evaluate", TASK, "--policy", &server.uri(), "--seed", SEED])
        .args([
            "--episodes",
            "1",
            "--image-size",
            "32",
            "--cameras",
            "front,wrist",
        ])
        .args(["--max-steps", "300", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    ok(&run);
    let seen = server.observations();
    assert!(!seen.is_empty());
    for obs in &seen {
        assert_eq!(
            obs["keys"],
            serde_json::json!([
                "observation/environment_state",
                "observation/image",
                "observation/state",
                "observation/wrist_image",
                "prompt"
            ]),
        );
        assert_eq!(
            obs["shapes"]["observation/wrist_image"],
            serde_json::json!([32, 32, 3])
        );
        assert_eq!(obs["dtypes"]["observation/wrist_image"], "uint8");
    }
    let files = knowdemo::dataset::list_episodes(&out).unwrap();
    assert_eq!(files.len(), 1);
    let episode = read_episode(&out.join(&files[0].file)).unwrap();
    assert_eq!(
        episode.wrist_camera,
        Some(knowdemo::dataset::WristCamera::panda(32))
    );
    assert!(episode
        .frames
        .iter()
        .all(|f| f.wrist_image.as_ref().is_some_and(|i| i.width == 32) && f.image.is_some()));
}

#[test]
fn failing_policies_fail_their_episode_with_the_reason_and_the_run_goes_on() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(dir.path(), &replay_streams(f), "shape,nan,stop:2");
    let out = dir.path().join("eval");
    ok(&evaluate(&server.uri(), &out, 3));
    let s = json(&out.join("summary.json"));
    let failures: Vec<_> = s["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["failure"].as_str().unwrap_or("").to_string())
        .collect();
    assert_eq!(
        failures,
        [
            "policy:bad_action:shape",
            "policy:bad_action:non_finite",
            "policy:disconnected"
        ],
        "{s:#}"
    );
    assert_eq!(s["succeeded"], 0);
    // each episode is recorded up to its failure
    assert_eq!(s["results"][2]["steps"], 20, "{s:#}");
    drop(server);

    let out = dir.path().join("unreachable");
    ok(&evaluate("ws://127.0.0.1:1", &out, 2));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["episodes"], 2);
    assert_eq!(s["failures"]["policy:unreachable"], 2, "{s:#}");
}

#[test]
fn bad_input_is_refused_with_exit_status_2() {
    let f = fixture();
    let dir = tempfile::tempdir().unwrap();
    let code = |policy: &str, seed: &str| {
        knowdemo()
            .args([
                "evaluate", TASK, "--policy", policy, "--seed", seed, "--out",
            ])
            .arg(dir.path().join("x"))
            .output()
            .unwrap()
            .status
            .code()
    };
    let replay = format!("replay:{}", f.data.display());
    assert_eq!(code("http://localhost:1", SEED), Some(2));
    assert_eq!(code("replay:/nonexistent/dataset", SEED), Some(2));
    assert_eq!(code(&replay, "4"), Some(2), "another run's states");
    let run = knowdemo()
        .args([
            "evaluate", TASK, "--policy", &replay, "--seed", SEED, "--out",
        ])
        .arg(&f.replay_out)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2), "a non-empty --out");
    let run = knowdemo()
        .args([
            "evaluate",
            TASK,
            "--policy",
            &replay,
            "--cameras",
            "front,side",
            "--out",
        ])
        .arg(dir.path().join("y"))
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2), "an unknown camera");
    assert!(String::from_utf8_lossy(&run.stderr).contains("unknown camera `side`"));
    assert!(!dir.path().join("y").exists());
}
