//! Subtask predicate monitors over a [`Rollout`] and the acceptance verdict.
//!
//! Conditions come from a `PlanRequest`'s steps ([`conditions_from_request`]: per transport, the grasp is
//! held, the object released and placed at rest near its goal on its support; per articulation, the joint
//! reaches its goal and the gripper touches only allowed links, a grasped one holds its handle while the
//! joint moves) plus explicit final [`Goal`]s (the form
//! the knowledge's conditions take). A rollout is accepted when it completed and every condition holds;
//! otherwise each failure names its subtask, its [`Predicate`] and what was measured ([`Failure`]).
//! One file per predicate family: [`grasp`], [`placement`], [`articulation`], [`clearance`].
//!
//! Grasp windows: the k-th run of frames with the force grasp on ([`RolloutFrame::grasping`]: from a
//! `Close` command until a wider width command) is the k-th grasp; the release is the first frame after it.

use std::collections::BTreeMap;

use nalgebra::Isometry3;

use crate::scene::{Layout, SceneIndex};

use super::rollout::{Rollout, RolloutFrame, SimStatus};

pub mod articulation;
pub mod clearance;
mod conditions;
pub mod failure;
pub mod grasp;
pub mod placement;

pub use articulation::{joint_fraction, ArticulationFailure};
pub use clearance::ClearanceFailure;
pub use conditions::{conditions_from_request, goal_conditions};
pub use failure::{Failure, Predicate, PredicateFailure};
pub use grasp::{grasp_windows, GraspFailure};
pub use placement::PlacementFailure;

/// Thresholds of the monitors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorOptions {
    /// Largest motion of the object relative to the TCP while held (m).
    pub grasp_slip_m: f64,
    /// Largest rotation of the object relative to the TCP while held (rad).
    pub grasp_slip_rad: f64,
    /// Time after the close command before the grasp reference is taken, while the fingers close (s).
    pub grasp_settle_s: f64,
    /// Time after the release command before robot contact counts against the release: the gripper's
    /// opening and the start of the withdrawal, while the object settles against the opening fingers (s).
    pub release_settle_s: f64,
    /// Time after the release command before a placement whose support moves later (a drawer closed after
    /// the object was put in) is measured, with `rest_duration_s` (s).
    pub place_settle_s: f64,
    /// Speed below which the object is at rest (m/s).
    pub rest_speed_m_s: f64,
    /// Time the object must be at rest at the end (s).
    pub rest_duration_s: f64,
    /// Largest distance between the final and the goal object position (m).
    pub placement_tolerance_m: f64,
    /// Region membership tolerance (m).
    pub region_tolerance_m: f64,
    /// Joint goal tolerance of articulation steps (m or rad).
    pub joint_tolerance: f64,
    /// Smallest TCP distance from the placed object at the end, the gripper's withdrawal (m).
    pub clearance_m: f64,
}

impl Default for MonitorOptions {
    fn default() -> Self {
        MonitorOptions {
            grasp_slip_m: 0.015,
            grasp_slip_rad: 0.25,
            grasp_settle_s: 0.5,
            release_settle_s: 0.8,
            place_settle_s: 0.3,
            rest_speed_m_s: 0.01,
            rest_duration_s: 0.5,
            placement_tolerance_m: 0.04,
            region_tolerance_m: 0.005,
            joint_tolerance: 0.02,
            clearance_m: 0.03,
        }
    }
}

/// A final goal condition (the knowledge's goal predicates).
#[derive(Debug, Clone, PartialEq)]
pub enum Goal {
    /// `entity`'s `joint` within `tolerance` (m or rad) of `target` at the end.
    JointState {
        entity: String,
        joint: String,
        target: f64,
        tolerance: f64,
    },
    /// The centre of the object's collision bounding box inside `entity`'s containment volume
    /// `volume_part` at the end (the volume moves with its joint).
    Contained {
        object: String,
        entity: String,
        volume_part: String,
    },
    /// The object's origin above `entity`'s support region `part` (inside its footprint, within 5 cm of it)
    /// and at rest at the end.
    OnSupport {
        object: String,
        entity: String,
        part: String,
    },
    /// `entity`'s `joint` at the end at least `min` and at most `max` (m or rad; an open or closed joint
    /// of the knowledge).
    JointRange {
        entity: String,
        joint: String,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// The object's z axis within `tolerance_rad` of the world's z axis at the end (an upright cup).
    Upright { object: String, tolerance_rad: f64 },
    /// No robot contact with the object in the final `rest_duration_s`.
    Released { object: String },
    /// The TCP more than `distance_m` away from `entity`'s `part` at the end (its volume region or its
    /// collision pieces' bounding box).
    GripperClear {
        entity: String,
        part: String,
        distance_m: f64,
    },
    /// The TCP more than `distance_m` away from the bounding box of all of `entity`'s collision pieces at
    /// the end (clearance from a whole object).
    GripperClearOf { entity: String, distance_m: f64 },
}

/// What a condition checks.
#[derive(Debug, Clone, PartialEq)]
pub enum Check {
    /// Between the `grasp`-th close command (after settling) and its release, the object's pose relative
    /// to the TCP moves less than the slip thresholds.
    GraspHeld {
        object: String,
        grasp: usize,
    },
    /// A grasped articulation: between the `grasp`-th close command (after settling) and its release, the
    /// pose of the link `joint` moves (the handle's link) relative to the TCP moves less than the slip
    /// thresholds while `joint` travels from `joint_start` towards `joint_goal` (at least
    /// [`grasp::HELD_TRAVEL_FRACTION`] of the way).
    HandleHeld {
        entity: String,
        joint: String,
        grasp: usize,
        joint_start: f64,
        joint_goal: f64,
    },
    /// After the `grasp`-th release (and settling), no robot contact with the object.
    ReleasedAfter {
        object: String,
        grasp: usize,
    },
    /// At the end: the object at rest, within the placement tolerance of `world_from_object_goal`, inside a
    /// region of one of `support` (any region kind) at the final state.
    PlacedStable {
        object: String,
        world_from_object_goal: Isometry3<f64>,
        support: Vec<String>,
        /// When a later step moves one of the supports (a drawer closed over the placed object), the
        /// distance to the goal is measured when the object has settled after the `grasp`-th release,
        /// not at the end.
        support_moves_later: Option<usize>,
    },
    /// The TCP more than the clearance away from the object at the end.
    Withdrawn {
        object: String,
    },
    /// The joint within the tolerance of `target` at the end; when a later step moves the same joint
    /// again (a drawer opened, then closed), at some frame instead (`at_end: false`).
    JointReached {
        entity: String,
        joint: String,
        target: f64,
        at_end: bool,
    },
    /// The robot touched `entity` only on `allowed` links (`entity/link`), and touched one of them.
    ContactAllowed {
        entity: String,
        allowed: Vec<String>,
    },
    Goal(Goal),
}

impl Check {
    /// The predicate a failure of this check is counted under.
    pub fn predicate(&self) -> Predicate {
        match self {
            Check::GraspHeld { .. } | Check::HandleHeld { .. } => Predicate::GraspHeld,
            Check::ReleasedAfter { .. } => Predicate::Released,
            Check::PlacedStable { .. } => Predicate::PlacedStable,
            Check::Withdrawn { .. } => Predicate::GripperWithdrawn,
            Check::JointReached { .. } => Predicate::JointState,
            Check::ContactAllowed { .. } => Predicate::ContactAllowed,
            Check::Goal(Goal::JointState { .. }) => Predicate::JointState,
            Check::Goal(Goal::JointRange { .. }) => Predicate::JointState,
            Check::Goal(Goal::Upright { .. }) => Predicate::Orientation,
            Check::Goal(Goal::GripperClearOf { .. }) => Predicate::GripperClear,
            Check::Goal(Goal::Contained { .. }) => Predicate::Contained,
            Check::Goal(Goal::OnSupport { .. }) => Predicate::OnSupport,
            Check::Goal(Goal::Released { .. }) => Predicate::Released,
            Check::Goal(Goal::GripperClear { .. }) => Predicate::GripperClear,
        }
    }
}

/// One monitored condition of a subtask (`final_goal` for explicit goals).
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    pub subtask: String,
    pub check: Check,
}

/// The acceptance decision: every condition held and the simulation completed.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub accepted: bool,
    pub failures: Vec<PredicateFailure>,
}

impl Verdict {
    /// Failures counted by `subtask/predicate` (for run statistics).
    pub fn counts(&self) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for f in &self.failures {
            *out.entry(f.key()).or_insert(0) += 1;
        }
        out
    }
}

/// The subtask name of explicit final goals.
pub const FINAL_GOAL: &str = "final_goal";

/// The subtask name of the simulation's own failures.
const SIMULATION: &str = "simulation";

/// The layout of a frame: entity poses and joint positions as simulated.
pub fn layout_at(frame: &RolloutFrame, seed: Option<u64>) -> Layout {
    Layout {
        seed,
        world_from_entity: frame.world_from_entity.clone(),
        joint_positions: frame.joint_positions.clone(),
    }
}

/// What every check reads: the scene, the rollout, its last frame and final layout, the grasp windows and
/// the thresholds.
struct Context<'a> {
    index: &'a SceneIndex,
    rollout: &'a Rollout,
    last: &'a RolloutFrame,
    final_layout: &'a Layout,
    windows: &'a [(usize, usize)],
    options: &'a MonitorOptions,
}

/// Evaluates the conditions over the rollout. A diverged simulation fails the `simulation` subtask's
/// `completed` predicate (the other conditions are still evaluated on the frames recorded).
pub fn evaluate(
    index: &SceneIndex,
    rollout: &Rollout,
    conditions: &[Condition],
    options: &MonitorOptions,
) -> Verdict {
    let mut failures = Vec::new();
    let simulation = |failure| PredicateFailure {
        subtask: SIMULATION.into(),
        predicate: Predicate::Completed,
        failure,
    };
    if let SimStatus::Diverged { reason } = &rollout.status {
        failures.push(simulation(Failure::Diverged {
            reason: reason.clone(),
        }));
    }
    let Some(last) = rollout.last() else {
        failures.push(simulation(Failure::NoFrames));
        return Verdict {
            accepted: false,
            failures,
        };
    };
    let final_layout = layout_at(last, None);
    let windows = grasp_windows(rollout);
    let cx = Context {
        index,
        rollout,
        last,
        final_layout: &final_layout,
        windows: &windows,
        options,
    };
    for c in conditions {
        if let Err(failure) = check(&cx, &c.check) {
            failures.push(PredicateFailure {
                subtask: c.subtask.clone(),
                predicate: c.check.predicate(),
                failure,
            });
        }
    }
    Verdict {
        accepted: failures.is_empty(),
        failures,
    }
}

fn check(cx: &Context<'_>, check: &Check) -> Result<(), Failure> {
    let o = cx.options;
    match check {
        Check::GraspHeld { object, grasp } => grasp::held(cx, object, *grasp),
        Check::HandleHeld {
            entity,
            joint,
            grasp,
            joint_start,
            joint_goal,
        } => grasp::handle_held(cx, entity, joint, *grasp, (*joint_start, *joint_goal)),
        Check::ReleasedAfter { object, grasp } => grasp::released_after(cx, object, *grasp),
        Check::PlacedStable {
            object,
            world_from_object_goal,
            support,
            support_moves_later,
        } => placement::placed_stable(
            cx,
            object,
            world_from_object_goal,
            support,
            *support_moves_later,
        ),
        Check::Withdrawn { object } => clearance::clear_of(cx, object, None, o.clearance_m),
        Check::JointReached {
            entity,
            joint,
            target,
            at_end: true,
        } => articulation::joint_at(cx.last, entity, joint, *target, o.joint_tolerance),
        Check::JointReached {
            entity,
            joint,
            target,
            at_end: false,
        } => articulation::joint_reached_once(cx, entity, joint, *target),
        Check::ContactAllowed { entity, allowed } => {
            articulation::contact_allowed(cx, entity, allowed)
        }
        Check::Goal(goal) => match goal {
            Goal::JointState {
                entity,
                joint,
                target,
                tolerance,
            } => articulation::joint_at(cx.last, entity, joint, *target, *tolerance),
            Goal::Contained {
                object,
                entity,
                volume_part,
            } => placement::contained(cx, object, entity, volume_part),
            Goal::OnSupport {
                object,
                entity,
                part,
            } => placement::on_support(cx, object, entity, part),
            Goal::JointRange {
                entity,
                joint,
                min,
                max,
            } => articulation::joint_in_range(cx, entity, joint, *min, *max),
            Goal::Upright {
                object,
                tolerance_rad,
            } => placement::upright(cx, object, *tolerance_rad),
            Goal::GripperClearOf { entity, distance_m } => {
                clearance::clear_of(cx, entity, None, *distance_m)
            }
            Goal::Released { object } => grasp::released_at_end(cx, object),
            Goal::GripperClear {
                entity,
                part,
                distance_m,
            } => clearance::clear_of(cx, entity, Some(part), *distance_m),
        },
    }
}

/// The object's pose at `frame`.
fn object_pose(frame: &RolloutFrame, object: &str) -> Result<Isometry3<f64>, Failure> {
    frame
        .world_from_entity
        .get(object)
        .copied()
        .ok_or_else(|| Failure::ObjectMissing {
            object: object.to_string(),
        })
}

/// The final layout, checked to hold `entity`.
fn layout_with(layout: &Layout, entity: &str, last: &RolloutFrame) -> Result<Layout, Failure> {
    if layout.is_present(entity) {
        Ok(layout.clone())
    } else {
        Err(Failure::EntityAbsent {
            entity: entity.to_string(),
            time_s: last.time_s,
        })
    }
}
