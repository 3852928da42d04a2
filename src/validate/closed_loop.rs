//! Closed-loop simulation requests as plain data: a [`ClosedLoopRequest`] (scene, x0, the policy to ask,
//! the action space, the control and recording rates) starts a session of the backend's closed-loop
//! simulation, which returns [`RolloutFrame`](super::RolloutFrame)s chunk by chunk and how it ended
//! ([`LoopEnd`]).
//!
//! Frames and units as in [`super::rollout`]: world frame = robot base, metres, radians, seconds.

use std::path::PathBuf;

use crate::scene::Camera;

use super::rollout::SimulationOptions;

/// What a policy's action holds (the dataset export's `--action`, see docs/training.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ActionSpace {
    /// `[8]`: the 7 arm joint targets (rad) and `gripper_close` (>= 0.5 closes).
    #[value(name = "joint-position", alias = "joint_position")]
    JointPosition,
    /// `[7]`: the TCP's position increment (m) and rotation vector (rad) in the base frame, then
    /// `gripper_close`.
    #[value(name = "eef-delta", alias = "eef_delta")]
    EefDelta,
}

impl ActionSpace {
    /// The bridge's name of the action space.
    pub fn as_str(self) -> &'static str {
        match self {
            ActionSpace::JointPosition => "joint_position",
            ActionSpace::EefDelta => "eef_delta",
        }
    }

    /// Entries per action.
    pub fn dim(self) -> usize {
        match self {
            ActionSpace::JointPosition => 8,
            ActionSpace::EefDelta => 7,
        }
    }
}

/// Where the actions come from.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicySpec {
    /// A fixed stream of actions (each [`ActionSpace::dim`] long), applied in order; the session ends when
    /// it is used up.
    Actions(Vec<Vec<f64>>),
    /// A server speaking openpi's websocket protocol at `uri` (`ws://HOST:PORT`).
    Websocket {
        uri: String,
        /// Time to connect and receive the server's metadata, s.
        open_timeout_s: f64,
        /// Time to wait for each reply, s.
        reply_timeout_s: f64,
    },
}

/// One closed-loop episode.
#[derive(Debug, Clone)]
pub struct ClosedLoopRequest {
    pub scene: PathBuf,
    /// x0's scene part in the `Layout::to_json` form (as in `PlanRequest::layout`).
    pub layout: serde_json::Value,
    /// The arm's configuration at x0, rad.
    pub q0: [f64; 7],
    /// The gripper's opening at x0, m.
    pub width0_m: f64,
    /// Policy steps per second.
    pub control_hz: f64,
    /// Recording rate, frames per second.
    pub rate_hz: f64,
    pub action: ActionSpace,
    /// Whether the observation holds the camera image (then the frames record it too).
    pub images: bool,
    /// Whether the frames record images even when the policy takes none.
    pub record_images: bool,
    /// The camera of the observation and the recording (`None`: the scene file's camera).
    pub camera: Option<Camera>,
    /// The camera on the hand (`None`: none): with `images` its image is in the observation too
    /// (`observation/wrist_image`), and the frames record it.
    pub wrist_camera: Option<crate::dataset::WristCamera>,
    /// The task instruction, the observation's `prompt`.
    pub prompt: String,
    /// The objects whose poses make the observation's `observation/environment_state` (world frame,
    /// position and x, y, z, w quaternion with w >= 0 each, in this order): the scene's movable entities
    /// sorted by id, the objects a recorded episode holds poses of.
    pub environment_objects: Vec<String>,
    /// The articulated joints whose positions follow the objects' poses in the environment state
    /// (`<entity>/<joint>`, m or rad, in this order).
    pub environment_joints: Vec<String>,
    /// Policy steps after which the session ends.
    pub max_steps: usize,
    pub policy: PolicySpec,
    pub options: SimulationOptions,
}

/// Why a closed-loop session ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopEnd {
    /// `policy_end` (the action stream is used up), `policy:<reason>` (no usable action:
    /// `unreachable`, `disconnected`, `timeout`, `server_error`, `bad_reply`, `bad_action:shape`,
    /// `bad_action:non_finite`, `bad_action:ik`), `diverged`, `max_steps`.
    pub kind: String,
    pub detail: String,
}

impl LoopEnd {
    /// Whether the policy failed to give a usable action.
    pub fn is_policy_failure(&self) -> bool {
        self.kind.starts_with("policy:")
    }
}
