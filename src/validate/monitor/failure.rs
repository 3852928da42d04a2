//! Why a monitored condition failed: the predicate it is counted under ([`Predicate`]) and what was
//! measured against what was required ([`Failure`], one enum per predicate family). `Display` of a
//! [`Failure`] is the detail text of the run summary.

use crate::scene::QueryError;

use super::articulation::ArticulationFailure;
use super::clearance::ClearanceFailure;
use super::grasp::GraspFailure;
use super::placement::PlacementFailure;
use crate::validate::labels::LabelFailure;

/// The predicates failures are counted under (`subtask/predicate` in summaries).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Predicate {
    /// The simulation ran to the end.
    Completed,
    GraspHeld,
    Released,
    PlacedStable,
    GripperWithdrawn,
    JointState,
    ContactAllowed,
    Orientation,
    GripperClear,
    Contained,
    OnSupport,
    LabelTarget,
    LabelContactPart,
    LabelInteractionMode,
    LabelSubtaskOrder,
}

impl Predicate {
    /// The predicate's name in failure reports and counts.
    pub fn key(self) -> &'static str {
        match self {
            Predicate::Completed => "completed",
            Predicate::GraspHeld => "grasp_held",
            Predicate::Released => "released",
            Predicate::PlacedStable => "placed_stable",
            Predicate::GripperWithdrawn => "gripper_withdrawn",
            Predicate::JointState => "joint_state",
            Predicate::ContactAllowed => "contact_allowed",
            Predicate::Orientation => "orientation",
            Predicate::GripperClear => "gripper_clear",
            Predicate::Contained => "contained",
            Predicate::OnSupport => "on_support",
            Predicate::LabelTarget => "label_target",
            Predicate::LabelContactPart => "label_contact_part",
            Predicate::LabelInteractionMode => "label_interaction_mode",
            Predicate::LabelSubtaskOrder => "label_subtask_order",
        }
    }
}

impl std::fmt::Display for Predicate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

/// What went wrong, with the measured and required values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Failure {
    /// The simulation diverged (the simulator's reason).
    #[error("{reason}")]
    Diverged { reason: String },
    #[error("no frames were recorded")]
    NoFrames,
    /// An object the condition needs has no pose in a frame.
    #[error("{object} is not in the rollout")]
    ObjectMissing { object: String },
    /// An entity is absent from the final layout.
    #[error("{entity} is not in the rollout (t = {time_s:.2} s)")]
    EntityAbsent { entity: String, time_s: f64 },
    /// A joint the condition needs has no position.
    #[error("{entity}/{joint} is not in the rollout")]
    JointMissing { entity: String, joint: String },
    /// A scene query the condition needs failed (an unknown part, a missing region).
    #[error(transparent)]
    Scene(#[from] QueryError),
    #[error(transparent)]
    Grasp(#[from] GraspFailure),
    #[error(transparent)]
    Placement(#[from] PlacementFailure),
    #[error(transparent)]
    Articulation(#[from] ArticulationFailure),
    #[error(transparent)]
    Clearance(#[from] ClearanceFailure),
    #[error(transparent)]
    Label(#[from] LabelFailure),
}

impl Failure {
    /// When the failure was observed in the rollout (s): the touch, the forbidden contact, the first frame
    /// of a slip past its limits.
    /// `None` for failures decided on the final state or over a whole window (an object off its goal at
    /// the end, an entity absent from the final layout, a joint that never reached its target), and for
    /// simulation and scene failures.
    pub fn observed_at_s(&self) -> Option<f64> {
        match self {
            Failure::Grasp(GraspFailure::Slipped { beyond_at_s, .. }) => Some(*beyond_at_s),
            Failure::Grasp(
                GraspFailure::TouchedAfterRelease { time_s, .. }
                | GraspFailure::TouchedAtEnd { time_s, .. },
            ) => Some(*time_s),
            Failure::Articulation(ArticulationFailure::ForbiddenContact { time_s, .. }) => {
                Some(*time_s)
            }
            _ => None,
        }
    }
}

/// One failed condition.
#[derive(Debug, Clone, PartialEq)]
pub struct PredicateFailure {
    pub subtask: String,
    pub predicate: Predicate,
    pub failure: Failure,
}

impl PredicateFailure {
    /// `subtask/predicate`, the key failures are counted by.
    pub fn key(&self) -> String {
        format!("{}/{}", self.subtask, self.predicate.key())
    }
}

impl std::fmt::Display for PredicateFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}: {}", self.subtask, self.predicate, self.failure)
    }
}
