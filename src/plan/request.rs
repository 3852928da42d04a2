//! What the planner receives for one candidate: the operators' output in execution order, in the
//! robot-base frame `W` (metres, radians). Resolution and the operators build it (paper, Algorithm 1,
//! lines 4-8); planning turns each step into timed segments (pre-grasp, grasp, lift, transfer, place,
//! release, withdraw, push) and checks them.
//!
//! Gripper poses are TCP poses (`panda_hand_tcp`): z is the approach direction (from the gripper toward
//! the contact), y the closing direction.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// One candidate's steps, ready to plan.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PlanRequest {
    /// The task folder name (e.g. `cup_in_drawer`).
    pub task: String,
    /// The candidate's index within the run.
    pub candidate: usize,
    /// The scene file the planning world is built from.
    pub scene: std::path::PathBuf,
    /// The sampled initial state x0 as the scene's `Layout` JSON (entity poses, joint positions, present
    /// distractors), handed unchanged to the bridge.
    pub layout: serde_json::Value,
    /// The robot's start configuration (radians).
    pub start_q: [f64; 7],
    /// The steps in execution order (the candidate's subtask order).
    pub steps: Vec<Step>,
    /// Labels carried through to the record (mode, strategy, order, bindings), opaque to the planner.
    #[serde(default)]
    pub labels: BTreeMap<String, String>,
}

/// One operator instance.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "operator", rename_all = "snake_case")]
pub enum Step {
    /// Grasp-and-transport followed by placement/release of a movable entity.
    Transport(TransportStep),
    /// A joint of an articulated entity moved by the gripper: grasped (handle) or pushed (surface).
    Articulate(ArticulateStep),
}

impl Step {
    /// The subtask this step executes.
    pub fn subtask(&self) -> &str {
        match self {
            Step::Transport(t) => &t.subtask,
            Step::Articulate(a) => &a.subtask,
        }
    }
}

/// Grasp an object, carry it along object waypoints, place it and release it, then withdraw.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TransportStep {
    pub subtask: String,
    /// The carried entity's id.
    pub object: String,
    /// The sampled grasp: object-from-TCP (`^oT_e(g)`).
    pub object_from_gripper: Isometry3<f64>,
    /// The grasp width (m) between the two contacts.
    pub grasp_width_m: f64,
    /// The object's pose at grasp time.
    pub world_from_object_start: Isometry3<f64>,
    /// Object waypoints from lift to above the placement (eq. 2 maps each to a TCP target); the last is
    /// the pre-place pose. May be empty (then lift, transfer in free space, descend).
    pub world_from_object_waypoints: Vec<Isometry3<f64>>,
    /// The sampled placement: the object's resting pose at release.
    pub world_from_object_goal: Isometry3<f64>,
    /// Lift height after grasping and descent height before placing (m, along world z).
    pub lift_m: f64,
    /// How far the gripper retreats after release (m, opposite its approach axis).
    pub withdraw_m: f64,
    /// Entities the carried object may touch while being grasped and placed (its supports at the start
    /// and at the goal).
    #[serde(default)]
    pub support: Vec<String>,
    /// An orientation condition held while carried: the object's z axis stays within this angle of the
    /// world's z axis (upright cups), checked at every planned configuration.
    #[serde(default)]
    pub upright_tolerance_rad: Option<f64>,
    /// Further admissible grasps of the same strategy and approach rule (best first, mutually distinct),
    /// whose release at `world_from_object_goal` was checked too: a goal set the planner tries in order
    /// when the sampled grasp cannot be planned (out of reach, blocked pre-grasp or extraction).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alternative_grasps: Vec<GraspOption>,
}

/// One grasp of a transport's goal set.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct GraspOption {
    /// Object-from-TCP (`^oT_e(g)`).
    pub object_from_gripper: Isometry3<f64>,
    /// The grasp width (m) between the two contacts.
    pub grasp_width_m: f64,
}

/// How an articulation is driven.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum ArticulationMode {
    /// The handle is grasped and the gripper moves with the part.
    Grasped,
    /// A surface of the part is pushed with the closed gripper.
    Push,
}

/// Move an articulated joint from `joint_start` to `joint_goal` with the gripper in contact.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ArticulateStep {
    pub subtask: String,
    /// The articulated entity's id and the joint name (`cabinet`, `drawer_joint`).
    pub entity: String,
    pub joint: String,
    pub mode: ArticulationMode,
    /// Joint positions (m or rad) at the start and the end of the interaction.
    pub joint_start: f64,
    pub joint_goal: f64,
    /// TCP poses along the interaction with the joint position at each: the first is the contact pose
    /// (after the approach), the last the pose at `joint_goal`. Built from the part geometry (contact,
    /// normal, joint axis, displacement) or the retargeted reference motion.
    pub gripper_path: Vec<(f64, Isometry3<f64>)>,
    /// Approach offset before contact along the TCP's -z (m), and retreat after the interaction.
    pub approach_m: f64,
    pub withdraw_m: f64,
    /// Finger opening (m per finger) during the interaction: open around a handle, closed for a push.
    pub fingers_m: f64,
    /// The entity's links the gripper may touch (e.g. `cabinet/drawer`).
    pub allowed_contacts: Vec<String>,
    /// Other admissible grips of the same contact: rotations of the TCP about its own origin (applied on
    /// the right of every `gripper_path` pose, so the TCP stays rigidly attached to the part) that keep the
    /// approach inside the approach cone and a handle between the fingers. The planner tries the nominal
    /// path first, then these in order. Empty: the nominal path only.
    #[serde(default)]
    pub contact_alternatives: Vec<UnitQuaternion<f64>>,
}

/// The TCP's approach axis (its z axis) in the world frame.
pub fn approach_axis(world_from_gripper: &Isometry3<f64>) -> Unit<Vector3<f64>> {
    Unit::new_normalize(world_from_gripper.rotation * Vector3::z())
}
