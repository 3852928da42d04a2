//! The attempt stage's tunables: sample counts, distances and resolutions of the sampled steps.

/// Surface samples drawn per approach cone per attempt (count).
pub const GRASP_SURFACE_SAMPLES: usize = 250;
/// Gripper clearance against other entities during grasp filtering (m).
pub const GRASP_CLEARANCE_M: f64 = 0.003;
/// Placements drawn per attempt and destination entity (count; each up to [`PLACEMENT_TRIES`] tries).
pub const PLACEMENT_DRAWS: usize = 12;
/// Placements drawn per attempt and destination entity when later transports may place objects there
/// too (count; each followed by the lookahead's draws for those objects).
pub const PLACEMENT_DRAWS_WITH_LOOKAHEAD: usize = 48;
/// Placement draws per later object in the lookahead after one draw of the current object (count).
pub const LOOKAHEAD_DRAWS: usize = 12;
/// Poses checked along a later object's place descent in the lookahead (count).
pub const DESCENT_CHECKS: usize = 4;
/// Sampler tries per placement draw (count).
pub const PLACEMENT_TRIES: usize = 40;
/// Grasps tried for a collision-free release at each sampled placement, best quality first (count).
pub const RELEASE_GRASPS: usize = 60;
/// How far a side-grasped object's placement yaw may differ from its start yaw (rad).
pub const SIDE_GRASP_YAW_RAD: f64 = 0.5;
/// Further grasps a transport's goal set holds besides the sampled one (count).
pub const ALTERNATIVE_GRASPS: usize = 7;
/// Lift of a transport above its start and pre-place height above its goal (m).
pub const LIFT_M: f64 = 0.08;
/// Withdrawal after a release or an articulation (m).
pub const WITHDRAW_M: f64 = 0.10;
/// The longest withdrawal a transport asks for (m).
pub const MAX_WITHDRAW_M: f64 = 0.30;
/// Approach distance to an articulation contact (m).
pub const ARTICULATION_APPROACH_M: f64 = 0.08;
/// Path resolution of articulations on prismatic joints (m).
pub const PRISMATIC_STEP_M: f64 = 0.02;
/// Path resolution of articulations on revolute joints (rad).
pub const REVOLUTE_STEP_RAD: f64 = 0.1;
/// Clearance a pushing hand keeps from the pushed entity's other contact parts (m).
pub const PUSH_PART_CLEARANCE_M: f64 = 0.003;
/// Rate the motion clips are sampled at (Hz).
pub const CLIP_RATE_HZ: f64 = 10.0;
