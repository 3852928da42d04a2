//! Articulations: a drawer or door moved along its gripper path (grasped or pushed), planned backwards from
//! the interaction for the nominal grip and the step's contact alternatives.

use std::time::Instant;

use nalgebra::{Isometry3, UnitQuaternion};
use rand_chacha::ChaCha8Rng;

use super::super::freespace::ArmQ;
use super::super::request::{ArticulateStep, ArticulationMode};
use super::super::trajectory::{GripperCommand, SegmentKind};
use super::cartesian::{backed_off, cartesian_line};
use super::failure::{fail, FailureReason, PlanFailure, PlanSegment};
use super::planner::Planner;
use super::port::TaskBackend;
use crate::robot::{FINGERS_OPEN_M, HOME};

impl<B: TaskBackend> Planner<'_, B> {
    /// Plans an articulation: for the nominal grip and then each of the step's contact alternatives, IK
    /// anchors at the contact (followed forward along the path) and at the path's end (followed
    /// backward) give candidate interaction paths; the first whose approach, interaction and withdrawal
    /// all solve, are collision-free and whose pre-contact pose is reachable in free space is kept.
    /// The reported failure is that of the grip that got furthest.
    ///
    /// `riding`: objects placed on the articulated entity earlier in the plan. They move with the part,
    /// rigidly with the gripper during the interaction, so they are checked at the contact (with the
    /// approach) and may touch during the interaction; afterwards their poses follow the part's motion.
    pub(super) fn articulate(
        &mut self,
        step: &ArticulateStep,
        riding: &[String],
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let sub = step.subtask.as_str();
        if step.gripper_path.is_empty() {
            return Err(fail(
                sub,
                PlanSegment::Approach,
                FailureReason::EmptyGripperPath,
            ));
        }
        let mut grips = vec![UnitQuaternion::identity()];
        grips.extend(step.contact_alternatives.iter().copied());
        let mut budget = ArticulationBudget {
            grips: MAX_ARTICULATION_GRIPS,
            transits: MAX_ARTICULATION_TRANSITS,
        };
        let mut best: Option<(u8, PlanFailure)> = None;
        for grip in grips {
            if budget.grips == 0 || budget.transits == 0 {
                break;
            }
            budget.grips -= 1;
            let poses: Vec<(f64, Isometry3<f64>)> = step
                .gripper_path
                .iter()
                .map(|(v, p)| (*v, p * grip))
                .collect();
            match self.articulate_grip(step, &poses, riding, &mut budget, rng)? {
                Ok(()) => return Ok(()),
                Err((depth, f)) => {
                    if best.as_ref().is_none_or(|(d, _)| depth > *d) {
                        best = Some((depth, f));
                    }
                }
            }
        }
        Err(best.map_or_else(
            || fail(sub, PlanSegment::Approach, FailureReason::Ik),
            |(_, f)| f,
        ))
    }

    /// One grip of [`Planner::articulate`]: `Ok(Err((depth, failure)))` when this grip does not work
    /// (depth orders how far it got), `Err` for a fault.
    #[allow(clippy::type_complexity)]
    fn articulate_grip(
        &mut self,
        step: &ArticulateStep,
        poses: &[(f64, Isometry3<f64>)],
        riding: &[String],
        budget: &mut ArticulationBudget,
        rng: &mut ChaCha8Rng,
    ) -> Result<Result<(), (u8, PlanFailure)>, PlanFailure> {
        let sub = step.subtask.as_str();
        let joint = format!("{}/{}", step.entity, step.joint);
        let Some((_, contact)) = poses.first().copied() else {
            return Ok(Err((
                0,
                fail(sub, PlanSegment::Approach, FailureReason::EmptyGripperPath),
            )));
        };
        let grasped = step.mode == ArticulationMode::Grasped;
        // Fingers around the handle (or shut for a push) during the interaction; a grasp approaches with
        // them opened by a clearance on each side, closes, and keeps squeezing (a width command narrower
        // than the handle keeps the force grasp on) until it opens after the interaction.
        let fingers = step.fingers_m.clamp(0.0, FINGERS_OPEN_M);
        let approach_fingers = if grasped {
            (fingers + HANDLE_CLEARANCE_M).min(FINGERS_OPEN_M)
        } else {
            fingers
        };
        let grip = GripperCommand::Width {
            width_m: 2.0 * approach_fingers,
        };
        let kind = if grasped {
            SegmentKind::Articulate
        } else {
            SegmentKind::Push
        };
        let segment = if grasped {
            PlanSegment::Articulate
        } else {
            PlanSegment::Push
        };
        let held = if grasped {
            GripperCommand::Width { width_m: 0.0 }
        } else {
            grip
        };
        // The gripper path, finely interpolated, with the joint value interpolated alongside.
        let mut targets = Vec::new();
        let mut values = vec![step.joint_start];
        let mut prev = (step.joint_start, contact);
        for &(v, pose) in poses.iter().skip(1) {
            let line = cartesian_line(
                &prev.1,
                &pose,
                self.options.cartesian_step_m,
                self.options.cartesian_step_rad,
            );
            let n = line.len() as f64;
            for (k, p) in line.into_iter().enumerate() {
                targets.push(p);
                values.push(prev.0 + (v - prev.0) * (k as f64 + 1.0) / n);
            }
            prev = (v, pose);
        }
        let end = targets.last().copied().unwrap_or(contact);
        let (step_m, step_rad) = (
            self.options.cartesian_step_m,
            self.options.cartesian_step_rad,
        );
        let pre = backed_off(&contact, step.approach_m);
        let to_pre = cartesian_line(&contact, &pre, step_m, step_rad);
        let after = backed_off(&end, step.withdraw_m);
        let to_after = cartesian_line(&end, &after, step_m, step_rad);
        // Candidate interaction paths: forward from contact anchors, backward from end anchors.
        let mut backward_targets: Vec<Isometry3<f64>> =
            targets.iter().rev().skip(1).copied().collect();
        backward_targets.push(contact);
        let forward = self.anchors(sub, PlanSegment::Approach, &contact, ANCHORS_PER_END, rng)?;
        let backward = if targets.is_empty() {
            Vec::new()
        } else {
            self.anchors(sub, segment, &end, ANCHORS_PER_END, rng)?
        };
        if forward.is_empty() && backward.is_empty() {
            return Ok(Err((
                0,
                fail(sub, PlanSegment::Approach, FailureReason::Ik),
            )));
        }
        let mut order: Vec<(bool, ArmQ)> = Vec::new();
        for k in 0..forward.len().max(backward.len()) {
            if let Some(q) = forward.get(k) {
                order.push((true, *q));
            }
            if let Some(q) = backward.get(k) {
                order.push((false, *q));
            }
        }
        let mut best: Option<(u8, PlanFailure)> = None;
        let note = |best: &mut Option<(u8, PlanFailure)>, depth: u8, f: PlanFailure| {
            if best.as_ref().is_none_or(|(d, _)| depth > *d) {
                *best = Some((depth, f));
            }
        };
        for (is_forward, anchor) in order {
            let interaction = if is_forward {
                match self.chain(sub, segment, &targets, &anchor)? {
                    Ok(qs) => std::iter::once(anchor).chain(qs).collect::<Vec<_>>(),
                    Err(r) => {
                        note(&mut best, 1, fail(sub, segment, r));
                        continue;
                    }
                }
            } else {
                match self.chain(sub, segment, &backward_targets, &anchor)? {
                    Ok(qs) => {
                        let mut path: Vec<ArmQ> = std::iter::once(anchor).chain(qs).collect();
                        path.reverse();
                        path
                    }
                    Err(r) => {
                        note(&mut best, 1, fail(sub, segment, r));
                        continue;
                    }
                }
            };
            let (Some(q_contact), Some(q_end)) =
                (interaction.first().copied(), interaction.last().copied())
            else {
                continue;
            };
            let approach = match self.chain(sub, PlanSegment::Approach, &to_pre, &q_contact)? {
                Ok(qs) => {
                    let mut path: Vec<ArmQ> = qs.into_iter().rev().collect();
                    path.push(q_contact);
                    path
                }
                Err(r) => {
                    note(&mut best, 2, fail(sub, PlanSegment::Approach, r));
                    continue;
                }
            };
            let withdraw = match self.chain(sub, PlanSegment::Withdraw, &to_after, &q_end)? {
                Ok(qs) => std::iter::once(q_end).chain(qs).collect::<Vec<_>>(),
                Err(r) => {
                    note(&mut best, 3, fail(sub, PlanSegment::Withdraw, r));
                    continue;
                }
            };
            // Collisions: the approach and the interaction with the contact allowed, the joint moving along
            // the interaction; the withdrawal with the joint at its goal.
            self.state.attached = None;
            self.state.fingers_m = approach_fingers;
            self.state.allowed = step.allowed_contacts.clone();
            self.state.joints.insert(joint.clone(), step.joint_start);
            self.set_state(sub, PlanSegment::Approach)?;
            if !self.path_free(sub, PlanSegment::Approach, &approach, None)? {
                note(&mut best, 4, self.collision(sub, PlanSegment::Approach));
                continue;
            }
            self.state.fingers_m = fingers;
            self.state.allowed.extend(riding.iter().cloned());
            self.set_state(sub, segment)?;
            if !self.path_free(sub, segment, &interaction, Some((&joint, &values)))? {
                note(&mut best, 5, self.collision(sub, segment));
                continue;
            }
            self.state.allowed = step.allowed_contacts.clone();
            let poses_before = self.state.poses.clone();
            self.move_riding(riding, &contact, &end);
            self.state.joints.insert(joint.clone(), step.joint_goal);
            if grasped {
                self.state.fingers_m = FINGERS_OPEN_M;
            }
            self.set_state(sub, PlanSegment::Withdraw)?;
            let withdraw_free = self.path_free(sub, PlanSegment::Withdraw, &withdraw, None)?;
            self.state.poses = poses_before;
            if !withdraw_free {
                note(&mut best, 6, self.collision(sub, PlanSegment::Withdraw));
                continue;
            }
            // Free space to the pre-contact configuration.
            let Some(q_pre) = approach.first().copied() else {
                continue;
            };
            self.state.fingers_m = approach_fingers;
            self.state.allowed = vec![];
            self.state.joints.insert(joint.clone(), step.joint_start);
            self.set_state(sub, PlanSegment::Transit)?;
            budget.transits = budget.transits.saturating_sub(1);
            let before = self.segments.len();
            if let Err(f) = self.transit(
                sub,
                PlanSegment::Transit,
                SegmentKind::Transit,
                &q_pre,
                grip,
                rng,
            ) {
                if f.reason.is_fault() {
                    return Err(f);
                }
                self.segments.truncate(before);
                note(&mut best, 7, f);
                if budget.transits == 0 {
                    break;
                }
                continue;
            }
            self.push(sub, SegmentKind::Approach, approach, grip, None);
            if grasped {
                self.hold(sub, GripperCommand::Close);
            }
            self.push(sub, kind, interaction, held, Some((joint.clone(), values)));
            self.move_riding(riding, &contact, &end);
            self.state.joints.insert(joint.clone(), step.joint_goal);
            if grasped {
                self.hold(sub, GripperCommand::Open);
                self.state.fingers_m = FINGERS_OPEN_M;
            }
            let after_cmd = if grasped { GripperCommand::Open } else { grip };
            self.push(sub, SegmentKind::Withdraw, withdraw, after_cmd, None);
            self.state.allowed = vec![];
            return Ok(Ok(()));
        }
        Ok(Err(best.unwrap_or_else(|| {
            (0, fail(sub, PlanSegment::Approach, FailureReason::Ik))
        })))
    }

    /// Distinct IK solutions of `target` (at most `count`, the closest to the current configuration
    /// first), from the current configuration, [`HOME`] and random seeds.
    fn anchors(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        target: &Isometry3<f64>,
        count: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<ArmQ>, PlanFailure> {
        use rand::Rng;
        let mut seeds = vec![self.q, HOME];
        for _ in 0..ANCHOR_RANDOM_SEEDS {
            seeds.push(std::array::from_fn(|i| {
                rng.random_range(self.bounds.lower[i]..=self.bounds.upper[i])
            }));
        }
        let t = Instant::now();
        let sols = self
            .backend
            .ik_seeds(target, &seeds)
            .map_err(|e| self.fault(subtask, segment, e))?;
        self.add_time("ik", t);
        let q0 = self.q;
        let dist = |q: &ArmQ| (0..7).map(|i| (q[i] - q0[i]).powi(2)).sum::<f64>();
        let mut solved: Vec<ArmQ> = sols.into_iter().filter(|s| s.1).map(|s| s.0).collect();
        solved.sort_by(|a, b| dist(a).total_cmp(&dist(b)));
        let mut out: Vec<ArmQ> = Vec::new();
        for q in solved {
            let distinct = out
                .iter()
                .all(|p| (0..7).any(|i| (p[i] - q[i]).abs() > ANCHOR_DISTINCT_RAD));
            if distinct && out.len() < count {
                out.push(q);
            }
        }
        Ok(out)
    }

    /// Moves the riding objects' poses with the part, whose motion is that of the TCP rigidly attached
    /// to it, from `start` to `end`.
    fn move_riding(&mut self, riding: &[String], start: &Isometry3<f64>, end: &Isometry3<f64>) {
        let motion = end * start.inverse();
        for object in riding {
            if let Some(pose) = self.state.poses.get_mut(object) {
                *pose = motion * *pose;
            }
        }
    }
}

/// How much wider than the handle (m per finger) the fingers approach a handle grasp.
const HANDLE_CLEARANCE_M: f64 = 0.015;

/// Grips (the nominal one and contact alternatives) an articulation tries at most.
const MAX_ARTICULATION_GRIPS: usize = 40;
/// Free-space plans to a pre-contact configuration an articulation tries at most.
const MAX_ARTICULATION_TRANSITS: usize = 3;
/// IK anchors per end of an articulation path (contact and end).
const ANCHORS_PER_END: usize = 3;
/// Random IK seeds per anchor search (besides the current configuration and home).
const ANCHOR_RANDOM_SEEDS: usize = 10;
/// Two anchors are distinct when some joint differs by more than this (rad).
const ANCHOR_DISTINCT_RAD: f64 = 0.2;

struct ArticulationBudget {
    grips: usize,
    transits: usize,
}
