//! `--policy lerobot:PATH`: a LeRobot policy checkpoint (a `pretrained_model` folder as lerobot's training
//! writes it: `config.json`, `model.safetensors` and the pre-/post-processor files) served by
//! `knowdemo_bridge.lerobot_server` in the train venv (`scripts/setup-train`; torch and lerobot are not in
//! the embedded interpreter's venv) over openpi's websocket protocol on 127.0.0.1, at a port the server
//! picks and writes to a file once it listens. The evaluation then talks to it as to any `ws://` policy;
//! the server is killed when its [`LeRobotServer`] is dropped.
//!
//! The train venv's interpreter is `$KNOWDEMO_TRAIN_VENV/bin/python` when that variable is set (as
//! `scripts/setup-train` reads it), otherwise `<root>/.venv-train/bin/python`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Seconds a policy server may take to load its checkpoint and listen (importing torch and lerobot
/// dominates: 10-40 s on a loaded 2-core machine).
pub const START_TIMEOUT_S: f64 = 300.0;

/// The files a checkpoint folder must hold.
pub const CHECKPOINT_FILES: [&str; 2] = ["config.json", "model.safetensors"];

/// Why a LeRobot policy cannot be served. [`LeRobotError::is_input`] tells a bad checkpoint (exit 2) from
/// a missing train venv or a server fault.
#[derive(Debug, thiserror::Error)]
pub enum LeRobotError {
    /// The path is not a checkpoint folder (missing, not a folder, a file missing, a config that is not
    /// lerobot's).
    #[error("{}: not a LeRobot checkpoint: {reason}", path.display())]
    Checkpoint { path: PathBuf, reason: String },
    /// The server started but could not load the checkpoint.
    #[error("{}: the LeRobot policy cannot be loaded: {message}", path.display())]
    Load { path: PathBuf, message: String },
    /// The train venv's interpreter is missing.
    #[error("no train venv interpreter at {} (run scripts/setup-train)", python.display())]
    NoTrainVenv { python: PathBuf },
    /// The server did not start, or stopped before it listened.
    #[error("the policy server for {} did not start: {reason}", path.display())]
    Start { path: PathBuf, reason: String },
}

impl LeRobotError {
    /// Whether the error is about the checkpoint the user named, not the machine.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            LeRobotError::Checkpoint { .. } | LeRobotError::Load { .. }
        )
    }
}

/// The train venv's Python interpreter.
pub fn train_python() -> PathBuf {
    match std::env::var_os("KNOWDEMO_TRAIN_VENV").filter(|v| !v.is_empty()) {
        Some(venv) => PathBuf::from(venv).join("bin").join("python"),
        None => Path::new(crate::backend::project_root())
            .join(".venv-train")
            .join("bin")
            .join("python"),
    }
}

/// Checks that `path` is a checkpoint folder: [`CHECKPOINT_FILES`] present, `config.json` a JSON object
/// with a string `type` (the policy type lerobot's factory dispatches on).
pub fn check_checkpoint(path: &Path) -> Result<(), LeRobotError> {
    let bad = |reason: String| LeRobotError::Checkpoint {
        path: path.to_path_buf(),
        reason,
    };
    if !path.is_dir() {
        return Err(bad("no such folder".into()));
    }
    for name in CHECKPOINT_FILES {
        if !path.join(name).is_file() {
            return Err(bad(format!(
                "no {name} (expected a pretrained_model folder)"
            )));
        }
    }
    let config = path.join("config.json");
    let text = std::fs::read_to_string(&config).map_err(|e| bad(format!("config.json: {e}")))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("config.json: {e}")))?;
    if !value.get("type").is_some_and(serde_json::Value::is_string) {
        return Err(bad("config.json has no string `type`".into()));
    }
    Ok(())
}

/// A running policy server (killed on drop).
pub struct LeRobotServer {
    checkpoint: PathBuf,
    child: Child,
    dir: PathBuf,
}

impl LeRobotServer {
    /// Checks the checkpoint and starts its server (it loads in the background: see [`Self::wait_ready`]).
    pub fn spawn(checkpoint: &Path) -> Result<LeRobotServer, LeRobotError> {
        check_checkpoint(checkpoint)?;
        let python = train_python();
        if !python.is_file() {
            return Err(LeRobotError::NoTrainVenv { python });
        }
        let start = |reason: String| LeRobotError::Start {
            path: checkpoint.to_path_buf(),
            reason,
        };
        let absolute = checkpoint
            .canonicalize()
            .map_err(|e| start(format!("resolving the path: {e}")))?;
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir =
            std::env::temp_dir().join(format!("knowdemo-lerobot-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| start(format!("{}: {e}", dir.display())))?;
        let log = std::fs::File::create(dir.join("server.log"))
            .map_err(|e| start(format!("{}: {e}", dir.display())))?;
        let bridge = Path::new(crate::backend::project_root()).join("python_bridge");
        let child = Command::new(&python)
            .args(["-m", "knowdemo_bridge.lerobot_server", "--checkpoint"])
            .arg(&absolute)
            .arg("--port-file")
            .arg(dir.join("port"))
            .env("PYTHONPATH", &bridge)
            .env("HF_HUB_OFFLINE", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log))
            .spawn();
        let child = match child {
            Ok(c) => c,
            Err(e) => {
                let _ = std::fs::remove_dir_all(&dir);
                return Err(start(format!("{}: {e}", python.display())));
            }
        };
        Ok(LeRobotServer {
            checkpoint: checkpoint.to_path_buf(),
            child,
            dir,
        })
    }

    /// The server's `ws://127.0.0.1:PORT` once it listens. Errors: [`LeRobotError::Load`] when it exits
    /// with status 2 (the checkpoint does not load; its message), [`LeRobotError::Start`] when it exits
    /// otherwise or is not listening after `timeout`.
    pub fn wait_ready(&mut self, timeout: Duration) -> Result<String, LeRobotError> {
        let t = Instant::now();
        let port_file = self.dir.join("port");
        loop {
            if let Some(port) = std::fs::read_to_string(&port_file)
                .ok()
                .and_then(|s| s.trim().parse::<u16>().ok())
            {
                return Ok(format!("ws://127.0.0.1:{port}"));
            }
            let status = self
                .child
                .try_wait()
                .map_err(|e| self.start_error(format!("waiting for it: {e}")))?;
            if let Some(status) = status {
                let log = self.log_tail();
                return Err(if status.code() == Some(2) {
                    LeRobotError::Load {
                        path: self.checkpoint.clone(),
                        message: log
                            .lines()
                            .rev()
                            .find(|l| l.starts_with("error: "))
                            .map_or(log.clone(), |l| l.trim_start_matches("error: ").to_owned()),
                    }
                } else {
                    self.start_error(format!("it exited with {status}: {log}"))
                });
            }
            if t.elapsed() > timeout {
                let log = self.log_tail();
                return Err(self.start_error(format!(
                    "not listening after {} s: {log}",
                    timeout.as_secs()
                )));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn start_error(&self, reason: String) -> LeRobotError {
        LeRobotError::Start {
            path: self.checkpoint.clone(),
            reason,
        }
    }

    /// The last lines of the server's stderr.
    fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(self.dir.join("server.log")).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(5)..].join(" | ")
    }
}

impl Drop for LeRobotServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_without_the_checkpoint_files_is_refused_naming_the_path_and_file() {
        let dir = std::env::temp_dir().join(format!("knowdemo-ckpt-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let missing = check_checkpoint(&dir).unwrap_err();
        assert!(missing.is_input());
        assert!(missing.to_string().contains(&dir.display().to_string()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("config.json"), "{\"type\": \"act\"}").unwrap();
        let err = check_checkpoint(&dir).unwrap_err().to_string();
        assert!(err.contains("model.safetensors"), "{err}");
        std::fs::write(dir.join("model.safetensors"), b"").unwrap();
        std::fs::write(dir.join("config.json"), "[1]").unwrap();
        let err = check_checkpoint(&dir).unwrap_err().to_string();
        assert!(err.contains("`type`"), "{err}");
        std::fs::write(dir.join("config.json"), "{\"type\": \"act\"}").unwrap();
        assert!(check_checkpoint(&dir).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
