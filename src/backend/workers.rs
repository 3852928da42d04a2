//! Simulation in parallel: worker processes (`knowdemo sim-worker`, each with its own embedded Python and
//! Drake) that simulate one request at a time, so that `generate` keeps every core busy while the parent
//! plans, verifies and records.
//!
//! Protocol: one JSON line per message over the worker's stdin/stdout. The parent writes
//! [`request_json`]; the worker answers `{"reply": <simulate's dict>}` or
//! `{"error": {"reason": "python:RuntimeError", "message": "...", "interrupted": false}}`. The worker's
//! own stdout is moved to stderr before Python starts, so nothing the simulation prints can break the
//! protocol. A worker that dies is counted as that request's failure and replaced.
//!
//! Results are taken back in submission order ([`SimWorkers::wait`] names the ticket), which keeps a run's
//! output independent of which worker finished first.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use super::simulation::{
    check_request, request_json, rollout_from_reply, simulate, SimulationBackendError,
};
use crate::validate::{Rollout, SimulationRequest};

/// Errors of the worker pool that are not a request's own failure.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error("cannot start simulation worker {exe}: {source}")]
    Spawn {
        exe: PathBuf,
        source: std::io::Error,
    },
    #[error("no simulation in flight for ticket {0}")]
    UnknownTicket(usize),
    #[error("every simulation worker is busy")]
    Busy,
}

struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    ticket: Option<usize>,
}

/// A pool of simulation worker processes.
pub struct SimWorkers {
    exe: PathBuf,
    workers: Vec<Worker>,
    /// Requests in flight by ticket, for parsing their replies, with the request's own check (a request
    /// that fails it is never sent).
    pending: Vec<(usize, SimulationRequest, Result<(), SimulationBackendError>)>,
}

impl std::fmt::Debug for SimWorkers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimWorkers")
            .field("exe", &self.exe)
            .field("workers", &self.workers.len())
            .field("in_flight", &self.pending.len())
            .finish()
    }
}

fn spawn(exe: &PathBuf) -> Result<Worker, WorkerError> {
    let mut child = Command::new(exe)
        .arg("sim-worker")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|source| WorkerError::Spawn {
            exe: exe.clone(),
            source,
        })?;
    let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
        let _ = child.kill();
        return Err(WorkerError::Spawn {
            exe: exe.clone(),
            source: std::io::Error::other("no pipes to the worker"),
        });
    };
    Ok(Worker {
        child,
        stdin,
        stdout: BufReader::new(stdout),
        ticket: None,
    })
}

impl SimWorkers {
    /// Starts `n` workers from `exe` (the `knowdemo` binary). They load Python and Drake on their first
    /// request.
    ///
    /// Errors: [`WorkerError::Spawn`].
    pub fn start(exe: PathBuf, n: usize) -> Result<SimWorkers, WorkerError> {
        let workers = (0..n.max(1))
            .map(|_| spawn(&exe))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(SimWorkers {
            exe,
            workers,
            pending: Vec::new(),
        })
    }

    /// The number of workers.
    pub fn len(&self) -> usize {
        self.workers.len()
    }

    /// Whether the pool has no workers (never, once started).
    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    /// Whether a worker is free for [`submit`](Self::submit).
    pub fn has_idle(&self) -> bool {
        self.workers.iter().any(|w| w.ticket.is_none())
    }

    /// Hands `request` to an idle worker under `ticket`. A request that fails its own checks, or a worker
    /// that cannot be written to, gives its error at [`wait`](Self::wait).
    ///
    /// Errors: [`WorkerError::Busy`] when no worker is idle.
    pub fn submit(&mut self, ticket: usize, request: SimulationRequest) -> Result<(), WorkerError> {
        let Some(worker) = self.workers.iter_mut().find(|w| w.ticket.is_none()) else {
            return Err(WorkerError::Busy);
        };
        worker.ticket = Some(ticket);
        let checked = check_request(&request).and_then(|()| request_json(&request));
        let checked = checked.map(|json| {
            let mut line = json.to_string();
            line.push('\n');
            // A write error (the worker died) shows up as end-of-file at `wait`.
            let _ = worker
                .stdin
                .write_all(line.as_bytes())
                .and_then(|_| worker.stdin.flush());
        });
        self.pending.push((ticket, request, checked));
        Ok(())
    }

    /// Waits for the simulation of `ticket` and returns its rollout or its failure.
    ///
    /// Errors: the outer [`WorkerError::UnknownTicket`] for a ticket not in flight; the inner error is the
    /// request's own failure (a bad option, a Python fault in the worker, the worker dying:
    /// [`SimulationBackendError::Reply`] with `worker died`).
    pub fn wait(
        &mut self,
        ticket: usize,
    ) -> Result<Result<Rollout, SimulationBackendError>, WorkerError> {
        let Some(k) = self.pending.iter().position(|(t, _, _)| *t == ticket) else {
            return Err(WorkerError::UnknownTicket(ticket));
        };
        let (_, request, checked) = self.pending.remove(k);
        let Some(w) = self.workers.iter().position(|w| w.ticket == Some(ticket)) else {
            return Err(WorkerError::UnknownTicket(ticket));
        };
        if let Err(e) = checked {
            if let Some(worker) = self.workers.get_mut(w) {
                worker.ticket = None;
            }
            return Ok(Err(e));
        }
        let mut line = String::new();
        let read = match self.workers.get_mut(w) {
            Some(worker) => worker.stdout.read_line(&mut line),
            None => return Err(WorkerError::UnknownTicket(ticket)),
        };
        let died = !matches!(read, Ok(n) if n > 0);
        if died {
            // replace the dead worker; the request counts as failed
            if let Some(worker) = self.workers.get_mut(w) {
                let _ = worker.child.kill();
                let _ = worker.child.wait();
            }
            let fresh = spawn(&self.exe)?;
            if let Some(slot) = self.workers.get_mut(w) {
                *slot = fresh;
            }
            return Ok(Err(SimulationBackendError::Reply(
                "the simulation worker died".into(),
            )));
        }
        if let Some(worker) = self.workers.get_mut(w) {
            worker.ticket = None;
        }
        Ok(parse_answer(&request, &line))
    }
}

fn parse_answer(
    request: &SimulationRequest,
    line: &str,
) -> Result<Rollout, SimulationBackendError> {
    let mut v: serde_json::Value = serde_json::from_str(line)
        .map_err(|e| SimulationBackendError::Reply(format!("worker answer: {e}")))?;
    if let Some(reply) = v.get_mut("reply").map(serde_json::Value::take) {
        return rollout_from_reply(request, reply);
    }
    let e = v.get("error").cloned().unwrap_or_default();
    if e.get("interrupted").and_then(serde_json::Value::as_bool) == Some(true) {
        return Err(SimulationBackendError::Bridge(
            knowdemo_ffi::BridgeError::Interrupted,
        ));
    }
    Err(SimulationBackendError::Worker {
        reason: e
            .get("reason")
            .and_then(serde_json::Value::as_str)
            .unwrap_or("worker")
            .to_string(),
        message: e
            .get("message")
            .and_then(serde_json::Value::as_str)
            .unwrap_or_default()
            .to_string(),
    })
}

impl Drop for SimWorkers {
    fn drop(&mut self) {
        for w in &mut self.workers {
            let _ = w.child.kill();
            let _ = w.child.wait();
        }
    }
}

/// The worker's loop (`knowdemo sim-worker`): reads requests from stdin until it closes, simulates each
/// through this process's bridge and answers on the original stdout (fd 1 is pointed at stderr first).
///
/// Errors: I/O on the protocol channel.
#[allow(
    unsafe_code,
    reason = "dup2 and from_raw_fd on the standard descriptors"
)]
pub fn worker_main() -> std::io::Result<()> {
    use std::os::fd::FromRawFd;
    // SAFETY: dup/dup2 on the process's own standard descriptors before any other thread writes to them.
    let protocol = unsafe {
        let fd = libc_dup(1)?;
        if libc::dup2(2, 1) < 0 {
            return Err(std::io::Error::last_os_error());
        }
        std::fs::File::from_raw_fd(fd)
    };
    let mut out = std::io::BufWriter::new(protocol);
    let stdin = std::io::stdin();
    for line in stdin.lock().lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let answer = match serde_json::from_str::<serde_json::Value>(&line) {
            Err(e) => {
                serde_json::json!({"error": {"reason": "worker:bad_request", "message": e.to_string()}})
            }
            Ok(request) => simulate_json(&request),
        };
        writeln!(out, "{answer}")?;
        out.flush()?;
    }
    Ok(())
}

#[allow(unsafe_code, reason = "dup of a descriptor")]
fn libc_dup(fd: i32) -> std::io::Result<i32> {
    // SAFETY: dup of a valid descriptor.
    let r = unsafe { libc::dup(fd) };
    if r < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(r)
    }
}

fn simulate_json(request: &serde_json::Value) -> serde_json::Value {
    let result = knowdemo_ffi::Bridge::get().and_then(|bridge| {
        knowdemo_ffi::json::call(bridge, "simulate.simulate", "simulate", "simulate", request)
    });
    match result {
        Ok(reply) => serde_json::json!({ "reply": reply }),
        Err(e) => serde_json::json!({"error": {
            "reason": e.reason(),
            "message": e.to_string(),
            "interrupted": matches!(e, knowdemo_ffi::BridgeError::Interrupted),
        }}),
    }
}

/// The default number of simulations at once: the machine's cores, at most 4.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism()
        .map(std::num::NonZeroUsize::get)
        .unwrap_or(1)
        .min(4)
}

/// Simulates in this process or through a worker pool.
#[derive(Debug)]
pub enum Simulator {
    /// One simulation at a time through this process's bridge.
    InProcess,
    Workers(SimWorkers),
}

impl Simulator {
    /// `jobs` <= 1: in process; else that many workers of `exe`.
    ///
    /// Errors: [`WorkerError::Spawn`].
    pub fn new(jobs: usize, exe: PathBuf) -> Result<Simulator, WorkerError> {
        if jobs <= 1 {
            Ok(Simulator::InProcess)
        } else {
            SimWorkers::start(exe, jobs).map(Simulator::Workers)
        }
    }

    /// Simulations that can run at once.
    pub fn capacity(&self) -> usize {
        match self {
            Simulator::InProcess => 1,
            Simulator::Workers(w) => w.len(),
        }
    }

    /// Simulates now (in process) and returns the result for [`take`](Self::take), or hands the request to
    /// a worker.
    pub fn start(
        &mut self,
        ticket: usize,
        request: SimulationRequest,
    ) -> Result<Option<Result<Rollout, SimulationBackendError>>, WorkerError> {
        match self {
            Simulator::InProcess => Ok(Some(simulate(&request))),
            Simulator::Workers(w) => {
                w.submit(ticket, request)?;
                Ok(None)
            }
        }
    }

    /// Waits for a worker's result.
    pub fn take(
        &mut self,
        ticket: usize,
    ) -> Result<Result<Rollout, SimulationBackendError>, WorkerError> {
        match self {
            Simulator::InProcess => Err(WorkerError::UnknownTicket(ticket)),
            Simulator::Workers(w) => w.wait(ticket),
        }
    }
}
