//! The closed-loop simulation through the bridge (`knowdemo_bridge.closed_loop`, JSON calls): a
//! [`ClosedLoopRequest`] starts a [`ClosedLoopSession`] in this process; [`ClosedLoopSession::advance`]
//! runs policy steps and returns the frames recorded meanwhile ([`Advance`]), parsed as the planned
//! rollouts' are; dropping the session frees its plant and policy connection.

use serde::Deserialize;
use serde_json::json;

use super::simulation::{base_json, frames_from_streams, SimulationBackendError};
use crate::plan::trajectory::GripperCommand;
use crate::validate::closed_loop::{ClosedLoopRequest, LoopEnd, PolicySpec};
use crate::validate::RolloutFrame;

/// What one call of the session returns.
#[derive(Debug, Clone)]
pub struct Advance {
    /// The frames recorded since the previous call (the first call's: x0's).
    pub frames: Vec<RolloutFrame>,
    /// How the session ended, once it has.
    pub end: Option<LoopEnd>,
    /// Policy steps applied so far.
    pub steps: usize,
    /// Simulated time so far, s.
    pub sim_time_s: f64,
    /// Wall-clock time of the session's calls so far (the policy's replies included), s.
    pub wall_time_s: f64,
    /// Wall-clock time spent waiting for the policy so far, s.
    pub policy_wall_s: f64,
    /// Recording rate (frames per second) and plant step (s).
    pub rate_hz: f64,
    pub time_step_s: f64,
}

#[derive(Deserialize)]
struct RawEnd {
    kind: String,
    detail: String,
}

#[derive(Deserialize)]
struct Reply {
    streams: super::simulation::Streams,
    end: Option<RawEnd>,
    steps: usize,
    sim_time_s: f64,
    wall_time_s: f64,
    policy_wall_s: f64,
    rate_hz: f64,
    time_step: f64,
    image_width: u32,
    image_height: u32,
    /// The wrist camera's image size (0 without a wrist camera).
    #[serde(default)]
    wrist_image_width: u32,
    #[serde(default)]
    wrist_image_height: u32,
    #[serde(default)]
    session: Option<u64>,
}

/// A running closed-loop episode in the bridge.
#[derive(Debug)]
pub struct ClosedLoopSession {
    id: u64,
}

fn call(
    name: &'static str,
    function: &str,
    request: &serde_json::Value,
) -> Result<serde_json::Value, SimulationBackendError> {
    let bridge = knowdemo_ffi::Bridge::get()?;
    let _one_at_a_time = super::scene::drake_lock();
    Ok(knowdemo_ffi::json::call(
        bridge,
        name,
        "closed_loop",
        function,
        request,
    )?)
}

/// The request as the bridge reads it: [`base_json`]'s keys, x0, the rates, the action space, the
/// observation and the policy.
///
/// Errors: [`SimulationBackendError::Scene`] when the scene file does not load.
pub fn request_json(
    request: &ClosedLoopRequest,
) -> Result<serde_json::Value, SimulationBackendError> {
    let mut v = base_json(
        &request.options,
        &request.scene,
        &request.layout,
        request.camera.as_ref(),
        request.wrist_camera.as_ref(),
    )?;
    v["q0"] = json!(request.q0);
    v["width0"] = json!(request.width0_m);
    v["control_hz"] = json!(request.control_hz);
    v["rate_hz"] = json!(request.rate_hz);
    v["render"] = json!(request.record_images);
    v["images"] = json!(request.images);
    v["action"] = json!(request.action.as_str());
    v["prompt"] = json!(request.prompt);
    v["environment_objects"] = json!(request.environment_objects);
    v["environment_joints"] = json!(request.environment_joints);
    v["max_steps"] = json!(request.max_steps);
    v["policy"] = match &request.policy {
        PolicySpec::Actions(actions) => json!({"kind": "actions", "actions": actions}),
        PolicySpec::Websocket {
            uri,
            open_timeout_s,
            reply_timeout_s,
        } => json!({
            "kind": "websocket",
            "uri": uri,
            "open_timeout_s": open_timeout_s,
            "reply_timeout_s": reply_timeout_s,
        }),
    };
    Ok(v)
}

fn advance_from_reply(
    reply: serde_json::Value,
) -> Result<(Advance, Option<u64>), SimulationBackendError> {
    let r: Reply =
        serde_json::from_value(reply).map_err(|e| SimulationBackendError::Reply(e.to_string()))?;
    let close = r.streams.gripper_close.clone();
    let wrist_size = (r.wrist_image_width > 0 && r.wrist_image_height > 0)
        .then_some((r.wrist_image_width, r.wrist_image_height));
    let frames = frames_from_streams(
        r.streams,
        (r.image_width, r.image_height),
        wrist_size,
        |k, _| {
            let command = if close.get(k).copied().unwrap_or(false) {
                GripperCommand::Close
            } else {
                GripperCommand::Open
            };
            (command, None)
        },
    )?;
    Ok((
        Advance {
            frames,
            end: r.end.map(|e| LoopEnd {
                kind: e.kind,
                detail: e.detail,
            }),
            steps: r.steps,
            sim_time_s: r.sim_time_s,
            wall_time_s: r.wall_time_s,
            policy_wall_s: r.policy_wall_s,
            rate_hz: r.rate_hz,
            time_step_s: r.time_step,
        },
        r.session,
    ))
}

impl ClosedLoopSession {
    /// Builds the plant at x0 and connects to the policy; returns the session and x0's frame (a policy
    /// that cannot be reached ends the session at once: [`Advance::end`]).
    ///
    /// Errors: [`SimulationBackendError::BadOption`] for a control or recording rate, step or step limit
    /// that is not positive; the scene's, the bridge's (a Python fault) and a malformed reply.
    pub fn start(
        request: &ClosedLoopRequest,
    ) -> Result<(ClosedLoopSession, Advance), SimulationBackendError> {
        for (field, value) in [
            ("control_hz", request.control_hz),
            ("rate_hz", request.rate_hz),
            ("options.time_step_s", request.options.time_step_s),
            ("options.control_dt_s", request.options.control_dt_s),
            ("max_steps", request.max_steps as f64),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SimulationBackendError::BadOption { field, value });
            }
        }
        let reply = call("closed_loop.start", "start", &request_json(request)?)?;
        let (advance, id) = advance_from_reply(reply)?;
        let Some(id) = id else {
            return Err(SimulationBackendError::Reply("no session id".into()));
        };
        Ok((ClosedLoopSession { id }, advance))
    }

    /// Runs up to `steps` policy steps (`hold`: keeps the last targets without asking the policy).
    ///
    /// Errors: the bridge's (a Python fault) and a malformed reply.
    pub fn advance(&mut self, steps: usize, hold: bool) -> Result<Advance, SimulationBackendError> {
        let reply = call(
            "closed_loop.advance",
            "advance",
            &json!({"session": self.id, "steps": steps, "hold": hold}),
        )?;
        Ok(advance_from_reply(reply)?.0)
    }
}

impl Drop for ClosedLoopSession {
    fn drop(&mut self) {
        // a failure to free the session leaves a plant behind in the interpreter, nothing to report
        let _ = call("closed_loop.close", "close", &json!({"session": self.id}));
    }
}
