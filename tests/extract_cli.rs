//! `knowdemo extract` against a loopback OpenAI-compatible server that stands in for a remote
//! vision-language model: a real HTTP server on 127.0.0.1, run by this test on a thread, that records every
//! request and replays recorded answers (here: the bundled Close Microwave knowledge, first with an error
//! `check` rejects, then as it is). Also bad input (an undecodable video, an endpoint that hangs, an answer
//! that is not JSON), each exit 2 with the reason and nothing written; and `knowdemo evidence` on the
//! bundled tracks.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Arc, Mutex};

const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/close_microwave");

fn knowdemo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knowdemo"))
}

/// What the stand-in server does with each request, in turn (the last one repeats).
#[derive(Clone)]
enum Reply {
    /// A chat completion whose message content is this text.
    Content(String),
    /// Read the request and never answer.
    Hang,
}

struct Server {
    url: String,
    requests: Arc<Mutex<Vec<serde_json::Value>>>,
}

fn read_request(stream: &mut TcpStream) -> Option<(String, serde_json::Value)> {
    let mut reader = BufReader::new(stream.try_clone().ok()?);
    let mut line = String::new();
    reader.read_line(&mut line).ok()?;
    let start = line.trim().to_string();
    let mut length = 0usize;
    loop {
        let mut h = String::new();
        reader.read_line(&mut h).ok()?;
        let h = h.trim();
        if h.is_empty() {
            break;
        }
        if let Some((k, v)) = h.split_once(':') {
            if k.eq_ignore_ascii_case("content-length") {
                length = v.trim().parse().ok()?;
            }
        }
    }
    let mut body = vec![0u8; length];
    reader.read_exact(&mut body).ok()?;
    Some((start, serde_json::from_slice(&body).ok()?))
}

/// Starts the stand-in for a remote VLM: answers `POST /v1/chat/completions` with `replies` in turn.
fn serve(replies: Vec<Reply>) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let requests = Arc::new(Mutex::new(Vec::new()));
    let seen = requests.clone();
    std::thread::spawn(move || {
        let mut held = Vec::new();
        for (n, stream) in listener.incoming().enumerate() {
            let Ok(mut stream) = stream else { continue };
            let Some((start, body)) = read_request(&mut stream) else {
                continue;
            };
            assert_eq!(start, "POST /v1/chat/completions HTTP/1.1");
            seen.lock().unwrap().push(body);
            let reply = replies.get(n).or(replies.last()).cloned().unwrap();
            match reply {
                Reply::Hang => held.push(stream),
                Reply::Content(text) => {
                    let doc = serde_json::json!({
                        "id": format!("replay-{n}"), "object": "chat.completion", "model": "replay",
                        "choices": [{"index": 0, "finish_reason": "stop",
                                     "message": {"role": "assistant", "content": text}}],
                    })
                    .to_string();
                    let _ = write!(
                        stream,
                        "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{doc}",
                        doc.len()
                    );
                }
            }
        }
    });
    Server { url, requests }
}

/// An 8 s, 30 fps, 64x48 MP4 (a moving grey ramp) made with the bridge's encoder, like the bundled task's
/// source video.
fn video(dir: &Path) -> PathBuf {
    let path = dir.join("demo.mp4");
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let script = format!(
        "import numpy as np\nfrom knowdemo_bridge import video\n\
imgs = (np.full((48, 64, 3), (8 * k) % 256, np.uint8) for k in range(241))\n\
video.write_mp4({:?}, imgs, 30.0)\n",
        path.to_str().unwrap()
    );
    let out = Command::new(python).args(["-c", &script]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

fn extract(server: &str, video: &Path, out: &Path, extra: &[&str]) -> Output {
    knowdemo()
        .arg("extract")
        .arg(video)
        .args(["--scene", &format!("{TASK}/scene.json")])
        .args(["--tracks", &format!("{TASK}/motion")])
        .args([
            "--endpoint",
            server,
            "--model",
            "qwen2.5-vl-replay",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .env_remove("KNOWDEMO_API_KEY")
        .env("OPENAI_API_KEY", "test-key")
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Nothing at `out` and no staging folder beside it.
fn nothing_written(out: &Path) {
    assert!(!out.exists(), "{} was written", out.display());
    let parent = out.parent().unwrap();
    let left: Vec<_> = std::fs::read_dir(parent)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("extract-partial"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

fn user_parts(request: &serde_json::Value, message: usize) -> Vec<serde_json::Value> {
    request["messages"][message]["content"]
        .as_array()
        .unwrap_or_else(|| panic!("message {message} has no content parts: {request}"))
        .clone()
}

#[test]
fn extract_requeries_with_the_errors_and_writes_a_task_that_check_and_generate_accept() {
    let valid = std::fs::read_to_string(format!("{TASK}/knowledge.json")).unwrap();
    // The recorded first answer names a contact part the door does not have: `check` rejects it.
    let broken = valid.replace(
        "\"part\": \"door_panel\",\n        \"mode\"",
        "\"part\": \"lid\",\n        \"mode\"",
    );
    assert_ne!(broken, valid);
    let server = serve(vec![Reply::Content(broken), Reply::Content(valid.clone())]);
    let dir = tempfile::tempdir().unwrap();
    let video = video(dir.path());
    let out = dir.path().join("task");
    let run = extract(&server.url, &video, &out, &["--fps", "2"]);
    assert!(run.status.success(), "{}", text(&run));

    let requests = server.requests.lock().unwrap().clone();
    assert_eq!(requests.len(), 2, "one re-query");
    let schema: serde_json::Value =
        serde_json::from_slice(&knowdemo().arg("schema").output().unwrap().stdout).unwrap();
    for r in &requests {
        assert_eq!(r["model"], "qwen2.5-vl-replay");
        assert_eq!(r["messages"][0]["role"], "system");
        assert_eq!(r["messages"][1]["role"], "user");
        let rf = &r["response_format"];
        assert_eq!(rf["type"], "json_schema");
        assert_eq!(rf["json_schema"]["strict"], true);
        assert!(rf["json_schema"]["name"].is_string());
        // The schema is `knowdemo schema` with the optional ambiguous_spans list.
        let mut sent = rf["json_schema"]["schema"].clone();
        assert!(sent["properties"]
            .as_object_mut()
            .unwrap()
            .remove("ambiguous_spans")
            .is_some());
        assert_eq!(sent, schema);
    }
    let first = user_parts(&requests[0], 1);
    let images: Vec<&str> = first
        .iter()
        .filter(|p| p["type"] == "image_url")
        .map(|p| p["image_url"]["url"].as_str().unwrap())
        .collect();
    assert_eq!(images.len(), 17, "8 s at 2 fps");
    assert!(images
        .iter()
        .all(|u| u.starts_with("data:image/jpeg;base64,")));
    assert!(first[0]["text"]
        .as_str()
        .unwrap()
        .contains("\"id\": \"microwave\""));
    assert!(first[1]["text"]
        .as_str()
        .unwrap()
        .starts_with("frame 0 at 0.000 s"));
    // The re-query: the first answer back as the assistant's, then the errors and a denser clip.
    let m = requests[1]["messages"].as_array().unwrap();
    assert_eq!(m.len(), 4);
    assert_eq!(m[2]["role"], "assistant");
    let again = user_parts(&requests[1], 3);
    let errors = again[0]["text"].as_str().unwrap();
    assert!(
        errors.contains("$.references.contacts[0].part") && errors.contains("lid"),
        "{errors}"
    );
    let dense = again.iter().filter(|p| p["type"] == "image_url").count();
    assert!(dense > 2, "a denser clip: {dense} frames");

    // The task folder: knowledge, scene, tracks, and the audit trail.
    for f in [
        "knowledge.json",
        "scene.json",
        "motion/door.json",
        "motion/microwave.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    for f in [
        "request-1.json",
        "response-1.json",
        "request-2.json",
        "response-2.json",
        "summary.json",
    ] {
        assert!(out.join("extract").join(f).is_file(), "extract/{f}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("extract/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["exchanges"].as_array().unwrap().len(), 2);
    assert!(!summary["exchanges"][0]["errors"]
        .as_array()
        .unwrap()
        .is_empty());
    assert!(summary["exchanges"][1]["errors"]
        .as_array()
        .unwrap()
        .is_empty());
    nothing_written(&dir.path().join("not-there"));

    let check = knowdemo().arg("check").arg(&out).output().unwrap();
    assert!(check.status.success(), "{}", text(&check));
    let data = dir.path().join("data");
    let generate = knowdemo()
        .arg("generate")
        .arg(&out)
        .args(["--budget", "2", "--no-images", "--jobs", "1", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(generate.status.success(), "{}", text(&generate));
    assert!(data.join("summary.json").is_file());
}

#[test]
fn an_answer_that_stays_invalid_exits_2_after_the_last_retry() {
    let server = serve(vec![Reply::Content(
        "Sure! The person closes the door.".into(),
    )]);
    let dir = tempfile::tempdir().unwrap();
    let video = video(dir.path());
    let out = dir.path().join("task");
    let run = extract(&server.url, &video, &out, &["--max-retries", "1"]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    let t = text(&run);
    assert!(
        t.contains("still not valid after 2 request(s)") && t.contains("the answer is not JSON"),
        "{t}"
    );
    assert_eq!(server.requests.lock().unwrap().len(), 2);
    nothing_written(&out);
}

#[test]
fn a_hanging_endpoint_times_out_with_exit_2() {
    let server = serve(vec![Reply::Hang]);
    let dir = tempfile::tempdir().unwrap();
    let video = video(dir.path());
    let out = dir.path().join("task");
    let run = extract(&server.url, &video, &out, &["--timeout-s", "1"]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(
        text(&run).contains("no answer within 1 s"),
        "{}",
        text(&run)
    );
    nothing_written(&out);
}

#[test]
fn an_undecodable_video_and_an_unreachable_endpoint_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.mp4");
    std::fs::write(&bad, b"this is not a video").unwrap();
    let out = dir.path().join("task");
    let server = serve(vec![Reply::Content("{}".into())]);
    let run = extract(&server.url, &bad, &out, &[]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(
        text(&run).contains("broken.mp4: cannot decode the video"),
        "{}",
        text(&run)
    );
    assert!(server.requests.lock().unwrap().is_empty());
    nothing_written(&out);

    let video = video(dir.path());
    let closed = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", closed.local_addr().unwrap());
    drop(closed);
    let run = extract(&url, &video, &out, &[]);
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(
        text(&run).contains("the endpoint is unreachable after 4 attempt(s)"),
        "{}",
        text(&run)
    );
    nothing_written(&out);
}

#[test]
fn evidence_of_the_bundled_drawer_task_shows_the_opening_and_the_banana_in_the_drawer() {
    let task = concat!(env!("CARGO_MANIFEST_DIR"), "/models/tasks/drawer_storage");
    let run = knowdemo()
        .args(["evidence", task, "--json"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", text(&run));
    let e: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(e["format"], "knowdemo.evidence/1");
    let spans = e["relative_motion"].as_array().unwrap();
    assert!(
        spans
            .iter()
            .any(|s| s["moving"] == "drawer" && s["relative_to"] == "cabinet"),
        "{spans:?}"
    );
    assert!(spans.iter().any(|s| s["moving"] == "banana"), "{spans:?}");
    let table = knowdemo().args(["evidence", task]).output().unwrap();
    assert!(table.status.success());
    let t = String::from_utf8_lossy(&table.stdout);
    assert!(
        t.contains("relative motion") && t.contains("contact candidates"),
        "{t}"
    );
    let empty = tempfile::tempdir().unwrap();
    let none = knowdemo()
        .arg("evidence")
        .arg(empty.path())
        .output()
        .unwrap();
    assert_eq!(none.status.code(), Some(2));
    assert!(text(&none).contains("no pose tracks"), "{}", text(&none));
}
