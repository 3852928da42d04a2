//! Subtask predicate monitors over a [`Rollout`] and the acceptance verdict.
//!
//! Conditions come from a `PlanRequest`'s steps ([`conditions_from_request`]: per transport, the grasp is
//! held, the object released and placed at rest near its goal on its support; per articulation, the joint
//! reaches its goal and the gripper touches only allowed links) plus explicit final [`Goal`]s (the form
//! the knowledge's conditions take). A rollout is accepted when it completed and every condition holds;
//! otherwise each failure names its subtask and predicate ([`PredicateFailure`]).
//!
//! Grasp windows: the k-th run of frames with the force grasp on ([`RolloutFrame::grasping`]: from a
//! `Close` command until a wider width command) is the k-th grasp; the release is the first frame after it.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3};

use crate::geometry::Aabb;
use crate::plan::request::{ArticulationMode, PlanRequest, Step};
use crate::scene::{Layout, SceneIndex};

use super::rollout::{Rollout, RolloutFrame, SimStatus};

/// Thresholds of the monitors (metres, radians, seconds, m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorOptions {
    /// Largest motion of the object relative to the TCP while held.
    pub grasp_slip_m: f64,
    pub grasp_slip_rad: f64,
    /// Time after the close command before the grasp reference is taken (fingers closing).
    pub grasp_settle_s: f64,
    /// Time after the release command before gripper contact counts against the release: the gripper's
    /// opening (`TaskPlanOptions::gripper_s`, 0.6 s) and the first 0.2 s of the withdrawal. While the
    /// fingers open, an object that tilted a few degrees in the pinch turns back upright against them
    /// or leans on the palm (1-2 N, measured on Cup-in-Drawer and Cup-to-Cabinet rollouts, the object
    /// left upright at its goal); touching it once the hand withdraws is a failed release.
    pub release_settle_s: f64,
    /// Time after the release command before a placement whose support moves later (a drawer closed
    /// after the object was put in) is measured, with `rest_duration_s`.
    pub place_settle_s: f64,
    /// At rest: speed below this for at least `rest_duration_s` at the end.
    pub rest_speed_m_s: f64,
    pub rest_duration_s: f64,
    /// Distance between the final and the goal object position.
    pub placement_tolerance_m: f64,
    /// Region membership tolerance.
    pub region_tolerance_m: f64,
    /// Joint goal tolerance (m or rad) for articulation steps.
    pub joint_tolerance: f64,
    /// Gripper withdrawal: TCP distance from the placed object at the end.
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
    /// The predicate's name in failure reports.
    pub fn predicate(&self) -> &'static str {
        match self {
            Check::GraspHeld { .. } => "grasp_held",
            Check::ReleasedAfter { .. } => "released",
            Check::PlacedStable { .. } => "placed_stable",
            Check::Withdrawn { .. } => "gripper_withdrawn",
            Check::JointReached { .. } => "joint_state",
            Check::ContactAllowed { .. } => "contact_allowed",
            Check::Goal(Goal::JointState { .. }) => "joint_state",
            Check::Goal(Goal::JointRange { .. }) => "joint_state",
            Check::Goal(Goal::Upright { .. }) => "orientation",
            Check::Goal(Goal::GripperClearOf { .. }) => "gripper_clear",
            Check::Goal(Goal::Contained { .. }) => "contained",
            Check::Goal(Goal::OnSupport { .. }) => "on_support",
            Check::Goal(Goal::Released { .. }) => "released",
            Check::Goal(Goal::GripperClear { .. }) => "gripper_clear",
        }
    }
}

/// One monitored condition of a subtask (`final_goal` for explicit goals).
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    pub subtask: String,
    pub check: Check,
}

/// One failed condition.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct PredicateFailure {
    pub subtask: String,
    pub predicate: String,
    /// What was measured against what was required.
    pub detail: String,
}

impl std::fmt::Display for PredicateFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}: {}", self.subtask, self.predicate, self.detail)
    }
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
            *out.entry(format!("{}/{}", f.subtask, f.predicate))
                .or_insert(0) += 1;
        }
        out
    }
}

/// The subtask name of explicit final goals.
pub const FINAL_GOAL: &str = "final_goal";

/// The conditions implied by a plan request's steps (grasp indices count the steps that close the gripper:
/// transports and grasped articulations, in order).
pub fn conditions_from_request(request: &PlanRequest) -> Vec<Condition> {
    let mut out = Vec::new();
    let mut grasp = 0;
    for (k, step) in request.steps.iter().enumerate() {
        match step {
            Step::Transport(t) => {
                let subtask = t.subtask.clone();
                let object = t.object.clone();
                out.push(Condition {
                    subtask: subtask.clone(),
                    check: Check::GraspHeld {
                        object: object.clone(),
                        grasp,
                    },
                });
                out.push(Condition {
                    subtask: subtask.clone(),
                    check: Check::ReleasedAfter {
                        object: object.clone(),
                        grasp,
                    },
                });
                let moves_later = request.steps.iter().skip(k + 1).any(
                    |later| matches!(later, Step::Articulate(b) if t.support.contains(&b.entity)),
                );
                out.push(Condition {
                    subtask: subtask.clone(),
                    check: Check::PlacedStable {
                        object: object.clone(),
                        world_from_object_goal: t.world_from_object_goal,
                        support: t.support.clone(),
                        support_moves_later: moves_later.then_some(grasp),
                    },
                });
                out.push(Condition {
                    subtask,
                    check: Check::Withdrawn { object },
                });
                grasp += 1;
            }
            Step::Articulate(a) => {
                let moved_again = request.steps.iter().skip(k + 1).any(|later| {
                    matches!(later, Step::Articulate(b) if b.entity == a.entity && b.joint == a.joint)
                });
                out.push(Condition {
                    subtask: a.subtask.clone(),
                    check: Check::JointReached {
                        entity: a.entity.clone(),
                        joint: a.joint.clone(),
                        target: a.joint_goal,
                        at_end: !moved_again,
                    },
                });
                if !a.allowed_contacts.is_empty() {
                    out.push(Condition {
                        subtask: a.subtask.clone(),
                        check: Check::ContactAllowed {
                            entity: a.entity.clone(),
                            allowed: a.allowed_contacts.clone(),
                        },
                    });
                }
                if a.mode == ArticulationMode::Grasped {
                    grasp += 1;
                }
            }
        }
    }
    out
}

/// `goals` as conditions of the [`FINAL_GOAL`] subtask.
pub fn goal_conditions(goals: &[Goal]) -> Vec<Condition> {
    goals
        .iter()
        .map(|g| Condition {
            subtask: FINAL_GOAL.to_string(),
            check: Check::Goal(g.clone()),
        })
        .collect()
}

/// Frame index ranges `[start, end)` of the runs of frames with the force grasp on, in order.
pub fn grasp_windows(rollout: &Rollout) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (k, f) in rollout.frames.iter().enumerate() {
        let closed = f.grasping;
        match (closed, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                out.push((s, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push((s, rollout.frames.len()));
    }
    out
}

/// The layout of a frame: entity poses and joint positions as simulated.
pub fn layout_at(frame: &RolloutFrame, seed: Option<u64>) -> Layout {
    Layout {
        seed,
        world_from_entity: frame.world_from_entity.clone(),
        joint_positions: frame.joint_positions.clone(),
    }
}

fn speed(frames: &[RolloutFrame], object: &str, k: usize) -> Option<f64> {
    let a = frames.get(k.checked_sub(1)?)?;
    let b = frames.get(k)?;
    let pa = a.world_from_entity.get(object)?.translation.vector;
    let pb = b.world_from_entity.get(object)?.translation.vector;
    let dt = b.time_s - a.time_s;
    (dt > 0.0).then(|| (pb - pa).norm() / dt)
}

/// How long (s) the object has been at rest at the end of the rollout.
fn rest_time(rollout: &Rollout, object: &str, speed_limit: f64) -> f64 {
    let frames = &rollout.frames;
    let Some(last) = frames.last() else {
        return 0.0;
    };
    let mut k = frames.len() - 1;
    while k > 0 {
        match speed(frames, object, k) {
            Some(v) if v < speed_limit => k -= 1,
            _ => break,
        }
    }
    frames.get(k).map(|f| last.time_s - f.time_s).unwrap_or(0.0)
}

fn distance_to_aabb(p: &Point3<f64>, b: &Aabb) -> f64 {
    let d = (b.min.coords - p.coords)
        .sup(&(p.coords - b.max.coords))
        .sup(&nalgebra::Vector3::zeros());
    d.norm()
}

/// The world bounding box of an entity's part at a layout: its volume/planar region's box, else its
/// collision pieces' box.
fn part_aabb(
    index: &SceneIndex,
    layout: &Layout,
    entity: &str,
    part: &str,
) -> Result<Aabb, String> {
    if let Ok(region) = index.world_region(layout, entity, part) {
        return Ok(region.aabb());
    }
    let meshes = index
        .part_collision_meshes(layout, entity, part)
        .map_err(|e| e.to_string())?;
    let mut aabbs = meshes.iter().filter_map(|m| m.aabb());
    let first = aabbs
        .next()
        .ok_or_else(|| format!("{entity}/{part} has no region and no collision pieces"))?;
    Ok(aabbs.fold(first, |a, b| Aabb {
        min: a.min.inf(&b.min),
        max: a.max.sup(&b.max),
    }))
}

/// The world bounding box of all of an entity's collision pieces at a layout.
fn entity_aabb(index: &SceneIndex, layout: &Layout, entity: &str) -> Result<Aabb, String> {
    let meshes = index
        .entity_collision_meshes(layout, entity)
        .map_err(|e| e.to_string())?;
    let mut aabbs = meshes.iter().filter_map(|(_, m)| m.aabb());
    let first = aabbs
        .next()
        .ok_or_else(|| format!("{entity} has no collision pieces"))?;
    Ok(aabbs.fold(first, |a, b| Aabb {
        min: a.min.inf(&b.min),
        max: a.max.sup(&b.max),
    }))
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
    if let SimStatus::Diverged { reason } = &rollout.status {
        failures.push(PredicateFailure {
            subtask: "simulation".into(),
            predicate: "completed".into(),
            detail: reason.clone(),
        });
    }
    let Some(last) = rollout.last() else {
        failures.push(PredicateFailure {
            subtask: "simulation".into(),
            predicate: "completed".into(),
            detail: "no frames were recorded".into(),
        });
        return Verdict {
            accepted: false,
            failures,
        };
    };
    let final_layout = layout_at(last, None);
    let windows = grasp_windows(rollout);
    for c in conditions {
        if let Err(detail) = check(
            index,
            rollout,
            last,
            &final_layout,
            &windows,
            &c.check,
            options,
        ) {
            failures.push(PredicateFailure {
                subtask: c.subtask.clone(),
                predicate: c.check.predicate().to_string(),
                detail,
            });
        }
    }
    Verdict {
        accepted: failures.is_empty(),
        failures,
    }
}

fn object_pose(frame: &RolloutFrame, object: &str) -> Result<Isometry3<f64>, String> {
    frame
        .world_from_entity
        .get(object)
        .copied()
        .ok_or_else(|| format!("{object} is not in the rollout"))
}

fn check(
    index: &SceneIndex,
    rollout: &Rollout,
    last: &RolloutFrame,
    final_layout: &Layout,
    windows: &[(usize, usize)],
    check: &Check,
    o: &MonitorOptions,
) -> Result<(), String> {
    let frames = &rollout.frames;
    match check {
        Check::GraspHeld { object, grasp } => {
            let Some(&(start, end)) = windows.get(*grasp) else {
                return Err(format!(
                    "the gripper grasped {} time(s); grasp {grasp} never happened",
                    windows.len()
                ));
            };
            let t_ref = frames.get(start).map(|f| f.time_s).unwrap_or(0.0) + o.grasp_settle_s;
            let held: Vec<&RolloutFrame> = frames
                .get(start..end)
                .unwrap_or(&[])
                .iter()
                .filter(|f| f.time_s >= t_ref)
                .collect();
            let Some(first) = held.first() else {
                return Err("the grasp window is shorter than the settling time".into());
            };
            let ref_rel = first.world_from_tcp.inverse() * object_pose(first, object)?;
            let (mut worst_m, mut worst_rad, mut at) = (0.0f64, 0.0f64, first.time_s);
            for f in &held {
                let rel = f.world_from_tcp.inverse() * object_pose(f, object)?;
                let dm = (rel.translation.vector - ref_rel.translation.vector).norm();
                let dr = rel.rotation.angle_to(&ref_rel.rotation);
                if dm > worst_m {
                    at = f.time_s;
                }
                worst_m = worst_m.max(dm);
                worst_rad = worst_rad.max(dr);
            }
            if worst_m > o.grasp_slip_m || worst_rad > o.grasp_slip_rad {
                return Err(format!(
                    "{object} moved {:.1} mm / {:.2} rad relative to the gripper (limits {:.1} mm / {:.2} rad), worst at t = {at:.2} s",
                    worst_m * 1e3,
                    worst_rad,
                    o.grasp_slip_m * 1e3,
                    o.grasp_slip_rad
                ));
            }
            Ok(())
        }
        Check::ReleasedAfter { object, grasp } => {
            let Some(&(_, end)) = windows.get(*grasp) else {
                return Err(format!("grasp {grasp} never happened"));
            };
            let Some(release) = frames.get(end) else {
                return Err(format!(
                    "the gripper never opened after grasp {grasp} (trajectory ends closed)"
                ));
            };
            let t = release.time_s + o.release_settle_s;
            if let Some(f) = frames
                .iter()
                .skip(end)
                .find(|f| f.time_s >= t && f.robot_touches(object, None))
            {
                return Err(format!(
                    "the robot touches {object} at t = {:.2} s, after the release at {:.2} s",
                    f.time_s, release.time_s
                ));
            }
            Ok(())
        }
        Check::PlacedStable {
            object,
            world_from_object_goal,
            support,
            support_moves_later,
        } => {
            let pose = object_pose(last, object)?;
            // the frame the distance to the goal is measured at: the end, or once settled after the
            // release when the support moves later
            let settled = support_moves_later.and_then(|grasp| {
                let &(_, end) = windows.get(grasp)?;
                let t = frames.get(end)?.time_s + o.place_settle_s + o.rest_duration_s;
                frames
                    .iter()
                    .skip(end)
                    .find(|f| f.time_s >= t)
                    .or_else(|| frames.last())
            });
            let goal_pose = match settled {
                Some(f) => object_pose(f, object)?,
                None => pose,
            };
            let rest = rest_time(rollout, object, o.rest_speed_m_s);
            if rest + 1e-9 < o.rest_duration_s {
                return Err(format!(
                    "{object} at rest for {rest:.2} s at the end (needs {:.2} s below {:.3} m/s)",
                    o.rest_duration_s, o.rest_speed_m_s
                ));
            }
            let off =
                (goal_pose.translation.vector - world_from_object_goal.translation.vector).norm();
            if off > o.placement_tolerance_m {
                return Err(format!(
                    "{object} rests {:.1} mm from its goal (tolerance {:.1} mm)",
                    off * 1e3,
                    o.placement_tolerance_m * 1e3
                ));
            }
            if !support.is_empty() {
                let p = Point3::from(pose.translation.vector);
                let in_support = index
                    .regions_containing(final_layout, &p, o.region_tolerance_m)
                    .iter()
                    .any(|r| support.contains(&r.entity.id))
                    || support.iter().any(|s| {
                        index.entity(s).is_some_and(|e| {
                            e.asset.parts.keys().any(|part| {
                                matches!(
                                    index.height_above_support(final_layout, s, part, &p),
                                    Ok(Some(h)) if (-o.region_tolerance_m..0.05).contains(&h)
                                )
                            })
                        })
                    });
                if !in_support {
                    return Err(format!(
                        "{object} at ({:.3}, {:.3}, {:.3}) is in no region of {}",
                        p.x,
                        p.y,
                        p.z,
                        support.join(", ")
                    ));
                }
            }
            Ok(())
        }
        Check::Withdrawn { object } => {
            let aabb = entity_aabb(index, &layout_with(final_layout, object, last)?, object)?;
            let d = distance_to_aabb(&last.tcp_point(), &aabb);
            if d <= o.clearance_m {
                return Err(format!(
                    "the TCP ends {:.1} mm from {object} (needs > {:.1} mm)",
                    d * 1e3,
                    o.clearance_m * 1e3
                ));
            }
            Ok(())
        }
        Check::JointReached {
            entity,
            joint,
            target,
            at_end: true,
        } => joint_check(last, entity, joint, *target, o.joint_tolerance),
        Check::JointReached {
            entity,
            joint,
            target,
            at_end: false,
        } => {
            if frames
                .iter()
                .any(|f| joint_check(f, entity, joint, *target, o.joint_tolerance).is_ok())
            {
                return Ok(());
            }
            let closest = frames
                .iter()
                .filter_map(|f| f.joint_positions.get(entity)?.get(joint).copied())
                .min_by(|a, b| (a - target).abs().total_cmp(&(b - target).abs()));
            Err(match closest {
                Some(q) => format!(
                    "{entity}/{joint} came closest to its target {target:.4} at {q:.4} (tolerance {:.4})",
                    o.joint_tolerance
                ),
                None => format!("{entity}/{joint} is not in the rollout"),
            })
        }
        Check::ContactAllowed { entity, allowed } => {
            let mut touched_allowed = false;
            let mut forbidden = BTreeMap::new();
            for f in frames {
                for c in f
                    .contacts
                    .iter()
                    .filter(|c| c.a.is_robot() && c.b.model == *entity)
                {
                    let label = format!("{}/{}", c.b.model, c.b.link);
                    if allowed.contains(&label) {
                        touched_allowed = true;
                    } else {
                        forbidden.entry(label).or_insert(f.time_s);
                    }
                }
            }
            if let Some((label, t)) = forbidden.iter().next() {
                return Err(format!(
                    "the robot touched {label} at t = {t:.2} s (allowed: {})",
                    allowed.join(", ")
                ));
            }
            if !touched_allowed {
                return Err(format!("the robot never touched {}", allowed.join(", ")));
            }
            Ok(())
        }
        Check::Goal(goal) => match goal {
            Goal::JointState {
                entity,
                joint,
                target,
                tolerance,
            } => joint_check(last, entity, joint, *target, *tolerance),
            Goal::Contained {
                object,
                entity,
                volume_part,
            } => {
                object_pose(last, object)?;
                let p = entity_aabb(index, final_layout, object)?.center();
                match index.point_in_volume(final_layout, entity, volume_part, &p) {
                    Ok(true) => Ok(()),
                    Ok(false) => Err(format!(
                        "{object} at ({:.3}, {:.3}, {:.3}) is outside {entity}/{volume_part}",
                        p.x, p.y, p.z
                    )),
                    Err(e) => Err(e.to_string()),
                }
            }
            Goal::OnSupport {
                object,
                entity,
                part,
            } => {
                let p = Point3::from(object_pose(last, object)?.translation.vector);
                let rest = rest_time(rollout, object, o.rest_speed_m_s);
                if rest + 1e-9 < o.rest_duration_s {
                    return Err(format!("{object} at rest for only {rest:.2} s at the end"));
                }
                match index.height_above_support(final_layout, entity, part, &p) {
                    Ok(Some(h)) if (-o.region_tolerance_m..0.05).contains(&h) => Ok(()),
                    Ok(Some(h)) => Err(format!(
                        "{object} is {:.1} mm above {entity}/{part}",
                        h * 1e3
                    )),
                    Ok(None) => Err(format!(
                        "{object} is outside the footprint of {entity}/{part}"
                    )),
                    Err(e) => Err(e.to_string()),
                }
            }
            Goal::JointRange {
                entity,
                joint,
                min,
                max,
            } => {
                let Some(q) = last.joint_positions.get(entity).and_then(|j| j.get(joint)) else {
                    return Err(format!("{entity}/{joint} is not in the rollout"));
                };
                let q = *q;
                if min.is_some_and(|m| q < m) || max.is_some_and(|m| q > m) {
                    let bound = |b: &Option<f64>| b.map_or("-".to_string(), |v| format!("{v:.4}"));
                    return Err(format!(
                        "{entity}/{joint} ends at {q:.4}, required in [{}, {}]",
                        bound(min),
                        bound(max)
                    ));
                }
                Ok(())
            }
            Goal::Upright {
                object,
                tolerance_rad,
            } => {
                let pose = object_pose(last, object)?;
                let z = pose.rotation * nalgebra::Vector3::z();
                let tilt = z.z.clamp(-1.0, 1.0).acos();
                if tilt > *tolerance_rad {
                    return Err(format!(
                        "{object} ends tilted {tilt:.3} rad from upright (tolerance {tolerance_rad:.3} rad)"
                    ));
                }
                Ok(())
            }
            Goal::GripperClearOf { entity, distance_m } => {
                let aabb = entity_aabb(index, &layout_with(final_layout, entity, last)?, entity)?;
                let d = distance_to_aabb(&last.tcp_point(), &aabb);
                if d <= *distance_m {
                    return Err(format!(
                        "the TCP ends {:.1} mm from {entity} (needs > {:.1} mm)",
                        d * 1e3,
                        distance_m * 1e3
                    ));
                }
                Ok(())
            }
            Goal::Released { object } => {
                let t = last.time_s - o.rest_duration_s;
                match frames
                    .iter()
                    .find(|f| f.time_s >= t && f.robot_touches(object, None))
                {
                    Some(f) => Err(format!(
                        "the robot touches {object} at t = {:.2} s",
                        f.time_s
                    )),
                    None => Ok(()),
                }
            }
            Goal::GripperClear {
                entity,
                part,
                distance_m,
            } => {
                let aabb = part_aabb(
                    index,
                    &layout_with(final_layout, entity, last)?,
                    entity,
                    part,
                )?;
                let d = distance_to_aabb(&last.tcp_point(), &aabb);
                if d <= *distance_m {
                    return Err(format!(
                        "the TCP ends {:.1} mm from {entity}/{part} (needs > {:.1} mm)",
                        d * 1e3,
                        distance_m * 1e3
                    ));
                }
                Ok(())
            }
        },
    }
}

/// The final layout, checked to hold `entity`.
fn layout_with(layout: &Layout, entity: &str, last: &RolloutFrame) -> Result<Layout, String> {
    if layout.is_present(entity) {
        Ok(layout.clone())
    } else {
        Err(format!(
            "{entity} is not in the rollout (t = {:.2} s)",
            last.time_s
        ))
    }
}

fn joint_check(
    last: &RolloutFrame,
    entity: &str,
    joint: &str,
    target: f64,
    tolerance: f64,
) -> Result<(), String> {
    let Some(q) = last.joint_positions.get(entity).and_then(|j| j.get(joint)) else {
        return Err(format!("{entity}/{joint} is not in the rollout"));
    };
    if (q - target).abs() > tolerance {
        return Err(format!(
            "{entity}/{joint} ends at {q:.4}, target {target:.4} +- {tolerance:.4}"
        ));
    }
    Ok(())
}

/// A joint's position as a fraction of its range (0 at the lower limit, 1 at the upper), for open/closed
/// goals; `None` when the entity or joint is unknown or has no limits.
pub fn joint_fraction(index: &SceneIndex, entity: &str, joint: &str, q: f64) -> Option<f64> {
    let e = index.entity(entity)?;
    let j = e.asset.joints.iter().find(|j| j.name == joint)?;
    let l = j.limits.as_ref()?;
    let range = l.upper - l.lower;
    (range > 0.0).then(|| (q - l.lower) / range)
}
