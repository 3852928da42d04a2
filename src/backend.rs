//! The backend adapter: the only module that talks to `knowdemo-ffi`. Domain modules hand it plain requests
//! (joint arrays, poses, ids) and get plain results back.

use crate::plan::timing::{SolverFailure, ToppraRequest, ToppraResponse, ToppraSolver};

fn solver_failure(e: knowdemo_ffi::BridgeError) -> SolverFailure {
    SolverFailure {
        reason: e.reason(),
        message: e.to_string(),
    }
}

/// Time parameterisation through the bridge: `knowdemo_bridge.timing.toppra` (a JSON call).
#[derive(Clone, Copy)]
pub struct TimingBackend {
    bridge: &'static knowdemo_ffi::Bridge,
}

impl std::fmt::Debug for TimingBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TimingBackend")
            .field("venv", &self.bridge.environment().venv)
            .finish()
    }
}

impl TimingBackend {
    /// Starts (or reuses) the embedded interpreter.
    ///
    /// Errors: the bridge's start-up failure (missing venv, wrong Python, missing packages), with how to
    /// fix it.
    pub fn connect() -> Result<Self, SolverFailure> {
        knowdemo_ffi::Bridge::get()
            .map(|bridge| Self { bridge })
            .map_err(solver_failure)
    }
}

impl ToppraSolver for TimingBackend {
    fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure> {
        let value = serde_json::to_value(request).map_err(|e| SolverFailure {
            reason: "bridge:argument".into(),
            message: format!("toppra request does not serialise: {e}"),
        })?;
        let out =
            knowdemo_ffi::json::call(self.bridge, "timing.toppra", "timing", "toppra", &value)
                .map_err(solver_failure)?;
        serde_json::from_value(out).map_err(|e| SolverFailure {
            reason: "bridge:response".into(),
            message: format!("timing.toppra returned an unexpected response: {e}"),
        })
    }
}
