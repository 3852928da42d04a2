//! Transfers: the grasped object carried from the end of its lift to a pre-place configuration whose place
//! descent solves, by Cartesian routes, a joint-space line or RRT-Connect.

use nalgebra::{Isometry3, Translation3};
use rand_chacha::ChaCha8Rng;

use super::super::freespace::ArmQ;
use super::super::request::TransportStep;
use super::super::trajectory::{GripperCommand, SegmentKind};
use super::cartesian::cartesian_line;
use super::failure::{fail, faulty, FailureReason, PlanFailure, PlanSegment};
use super::planner::Planner;
use super::port::TaskBackend;

impl<B: TaskBackend> Planner<'_, B> {
    /// Follows Cartesian transfer targets with the object attached; the path (not committed) or `None`
    /// when IK, the orientation condition or a collision rules this route out (another may still work).
    fn transfer_route(
        &mut self,
        sub: &str,
        targets: &[Isometry3<f64>],
        tcp_from_object: &Isometry3<f64>,
        upright_tolerance_rad: Option<f64>,
    ) -> Result<Option<Vec<ArmQ>>, PlanFailure> {
        let path = match self.follow(sub, PlanSegment::Transfer, targets) {
            Ok(path) => path,
            Err(f) if faulty(&f) => return Err(f),
            Err(_) => return Ok(None),
        };
        if let Some(t) = upright_tolerance_rad {
            if !self.upright_ok(sub, &path, tcp_from_object, t)? {
                return Ok(None);
            }
        }
        if !self.path_free(sub, PlanSegment::Transfer, &path, None)? {
            return Ok(None);
        }
        Ok(Some(path))
    }

    /// The transfer from the end of the lift (`lift`) to a pre-place configuration (above `preplace`)
    /// whose place descent to `place` solves and is free, with that descent: `(transfer, descent)`, neither
    /// committed. Tried in order: the reference waypoints, up-over-down routes ([`TRANSFER_RAISES_M`]),
    /// a joint-space line to one of [`JOINT_LINE_GOALS`] pre-place configurations, RRT-Connect (on the
    /// upright manifold when the object must stay upright).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn transfer(
        &mut self,
        step: &TransportStep,
        lift: &Isometry3<f64>,
        place: &Isometry3<f64>,
        preplace: &Isometry3<f64>,
        tcp_from_object: &Isometry3<f64>,
        closed: GripperCommand,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Vec<ArmQ>, Vec<ArmQ>), PlanFailure> {
        let sub = step.subtask.as_str();
        let tol = step.upright_tolerance_rad;
        let (lift, place, preplace, tcp_from_object) = (*lift, *place, *preplace, *tcp_from_object);
        let mut targets: Vec<Isometry3<f64>> = Vec::new();
        let mut from = lift;
        for w in &step.world_from_object_waypoints {
            let tcp = w * step.object_from_gripper;
            targets.extend(cartesian_line(
                &from,
                &tcp,
                TRANSFER_STEP_M,
                TRANSFER_STEP_RAD,
            ));
            from = tcp;
        }
        targets.extend(cartesian_line(
            &from,
            &preplace,
            TRANSFER_STEP_M,
            TRANSFER_STEP_RAD,
        ));
        // Routes, in order: the reference waypoints; up, over and down (raise to a safe height, move
        // above the pre-place pose, descend), then the same lower (near the edge of the workspace a high
        // route is out of reach), then the straight line. A route counts only when the place descent
        // from its end solves and is free too (it follows the transfer and is otherwise the first
        // segment to fail).
        let mut routes = vec![targets];
        for raise in TRANSFER_RAISES_M {
            let safe_z = lift.translation.z.max(preplace.translation.z) + raise;
            let up = Isometry3::from_parts(
                Translation3::new(lift.translation.x, lift.translation.y, safe_z),
                lift.rotation,
            );
            let over = Isometry3::from_parts(
                Translation3::new(preplace.translation.x, preplace.translation.y, safe_z),
                preplace.rotation,
            );
            let mut targets = cartesian_line(&lift, &up, TRANSFER_STEP_M, TRANSFER_STEP_RAD);
            targets.extend(cartesian_line(
                &up,
                &over,
                TRANSFER_STEP_M,
                TRANSFER_STEP_RAD,
            ));
            targets.extend(cartesian_line(
                &over,
                &preplace,
                TRANSFER_STEP_M,
                TRANSFER_STEP_RAD,
            ));
            routes.push(targets);
        }
        let mut place_failure: Option<PlanFailure> = None;
        let mut chosen: Option<(Vec<ArmQ>, Vec<ArmQ>)> = None;
        for targets in &routes {
            let Some(path) = self.transfer_route(sub, targets, &tcp_from_object, tol)? else {
                continue;
            };
            let Some(end) = path.last().copied() else {
                continue;
            };
            match self.place_from(sub, &end, &place, &step.support, step.withdraw_m)? {
                Ok(descent) => {
                    chosen = Some((path, descent));
                    break;
                }
                Err(f) => place_failure = Some(f),
            }
        }
        if chosen.is_none() {
            // The pre-place IK solutions whose place descent works, closest first: a joint-space line to
            // one of them if it keeps the orientation condition and is free, else RRT-Connect (on the
            // upright manifold when the object must stay upright) to the closest.
            let mut goals = Vec::new();
            let preplace_qs = match self.goal_qs(sub, PlanSegment::Transfer, &preplace) {
                Ok(qs) => qs,
                Err(f) if faulty(&f) => return Err(f),
                Err(f) => {
                    place_failure = Some(f);
                    Vec::new()
                }
            };
            for q_goal in preplace_qs {
                match self.place_from(sub, &q_goal, &place, &step.support, step.withdraw_m)? {
                    Ok(descent) => goals.push((q_goal, descent)),
                    Err(f) => place_failure = Some(f),
                }
            }
            if goals.is_empty() {
                // Goal first: the place pose solved directly (it is the harder one to reach: lower, and
                // the object's support below the hand), and the descent found by climbing from it to
                // the pre-place pose.
                for (q_goal, descent) in
                    self.descents_to(sub, &place, &preplace, &step.support, step.withdraw_m)?
                {
                    goals.push((q_goal, descent));
                }
            }
            if goals.is_empty() {
                return Err(place_failure
                    .unwrap_or_else(|| fail(sub, PlanSegment::Place, FailureReason::Ik)));
            }
            for (q_goal, descent) in goals.iter().take(JOINT_LINE_GOALS) {
                let path = vec![self.q, *q_goal];
                let upright = match tol {
                    Some(t) => self.upright_ok(sub, &path, &tcp_from_object, t)?,
                    None => true,
                };
                if upright && self.path_free(sub, PlanSegment::Transfer, &path, None)? {
                    chosen = Some((path, descent.clone()));
                    break;
                }
            }
            if chosen.is_none() {
                let Some((q_goal, descent)) = goals.first().cloned() else {
                    return Err(fail(sub, PlanSegment::Place, FailureReason::Ik));
                };
                let upright = tol.map(|t| (tcp_from_object, t));
                self.transit_constrained(
                    sub,
                    PlanSegment::Transfer,
                    SegmentKind::Transfer,
                    &q_goal,
                    &[],
                    closed,
                    upright,
                    rng,
                )?;
                let Some(seg) = self.segments.pop() else {
                    return Err(fail(sub, PlanSegment::Transfer, FailureReason::NoPath));
                };
                // The independent check of the planned transfer.
                if let Some(t) = tol {
                    if !self.upright_ok(sub, &seg.path, &tcp_from_object, t)? {
                        return Err(fail(sub, PlanSegment::Transfer, FailureReason::Orientation));
                    }
                }
                chosen = Some((seg.path, descent));
            }
        }
        let Some((transfer, descent)) = chosen else {
            return Err(fail(sub, PlanSegment::Transfer, FailureReason::NoPath));
        };
        Ok((transfer, descent))
    }
}

/// How many pre-place IK solutions a joint-space transfer line is tried to.
const JOINT_LINE_GOALS: usize = 4;

/// Heights (m) above the higher of lift and pre-place the up-over-down transfer routes rise to, in order;
/// the last (0) is the straight line between them.
const TRANSFER_RAISES_M: [f64; 3] = [0.10, 0.03, 0.0];
/// Translation step (m) of the Cartesian transfer routes.
const TRANSFER_STEP_M: f64 = 0.02;
/// Rotation step (rad) of the Cartesian transfer routes.
const TRANSFER_STEP_RAD: f64 = 0.1;
