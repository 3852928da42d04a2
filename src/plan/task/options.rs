//! The tunables of complete-task planning ([`TaskPlanOptions`]).

use super::super::freespace::FreeSpaceParams;

/// Options of complete-task planning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskPlanOptions {
    /// The free-space planner's tunables.
    pub free_space: FreeSpaceParams,
    /// Translation step (m) of the Cartesian interpolation of interaction segments.
    pub cartesian_step_m: f64,
    /// Rotation step (rad) of the Cartesian interpolation of interaction segments.
    pub cartesian_step_rad: f64,
    /// The largest joint change (rad) between two sequential IK solutions before the path counts as
    /// broken.
    pub max_ik_jump_rad: f64,
    /// The pre-grasp / pre-contact distance (m) along the TCP's -z.
    pub pregrasp_m: f64,
    /// Height (m) above the goal pose at which the object is released. The support may be touched
    /// within the planning world's touch allowance (5 mm), so this only keeps the object from being
    /// pressed into it; every millimetre more is a drop at release.
    pub place_clearance_m: f64,
    /// Seconds the gripper takes to close or open.
    pub gripper_s: f64,
    /// Velocity/acceleration/jerk scaling (0..1] of the Panda's limits.
    pub speed: f64,
    /// The same scaling (0..1] for transits (the empty hand in free space, nothing carried or touched;
    /// not capped by `speed`): where nothing is held or pushed a faster move changes no outcome, only
    /// the simulation's length.
    pub transit_speed: f64,
    /// Acceleration and jerk scaling (0..1] while an object is carried or a part pushed (capped by
    /// `speed`): gentler carrying for a two-finger pinch, and a pushed drawer that runs on when the hand
    /// slows does not hit its stop hard enough to spring back open.
    pub carry_acceleration: f64,
    /// Sampling period of the timed trajectory (s).
    pub dt: f64,
    /// The margin (m) free-space paths (transits, transfers) keep from the environment. A path is
    /// checked so that no robot point moves more than `free_space.max_step_m` between evaluated
    /// configurations, so a link can still dip up to half that step into a surface between two of them;
    /// a margin of more than half the step keeps the exact geometry clear, which the timed trajectory
    /// is checked against. Interaction segments touch and stay close by design and use the exact
    /// geometry.
    pub env_padding_m: f64,
}

impl Default for TaskPlanOptions {
    fn default() -> Self {
        TaskPlanOptions {
            free_space: FreeSpaceParams::default(),
            cartesian_step_m: 0.01,
            cartesian_step_rad: 0.08,
            max_ik_jump_rad: 0.3,
            pregrasp_m: 0.10,
            place_clearance_m: 0.001,
            gripper_s: 0.6,
            speed: 0.5,
            transit_speed: 0.8,
            carry_acceleration: 0.25,
            dt: 0.01,
            env_padding_m: 0.003,
        }
    }
}
