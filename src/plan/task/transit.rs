//! Transits: free-space motion of the arm (a direct edge, else RRT-Connect), through a retreat behind a
//! pre-grasp, or on the upright manifold for a carried object.

use std::time::Instant;

use nalgebra::Isometry3;
use rand_chacha::ChaCha8Rng;

use super::super::freespace::{self, ArmQ, FreeSpaceError, JointBox};
use super::super::trajectory::{GripperCommand, SegmentKind};
use super::cartesian::{backed_off, cartesian_line};
use super::failure::{fail, FailureReason, PlanFailure, PlanSegment};
use super::oracle::Oracle;
use super::planner::Planner;
use super::port::TaskBackend;

impl<B: TaskBackend> Planner<'_, B> {
    /// Free-space motion to `goal` (RRT-Connect when the direct edge is blocked).
    pub(super) fn transit(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        kind: SegmentKind,
        goal: &ArmQ,
        gripper: GripperCommand,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        self.transit_constrained(subtask, segment, kind, goal, &[], gripper, None, rng)
    }

    /// A transit to the pre-grasp `q_pre` (at `pregrasp`) through a retreat [`VIA_RETREAT_M`] further
    /// back along the approach axis. First a joint-space edge from the current configuration to the
    /// retreat's configuration (solved by sequential IK backward from `q_pre`, so the last leg is a
    /// straight approach), checked as every path; when it is blocked, RRT-Connect with the goal tree
    /// grown from `q_pre` along the retreat first ([`freespace::plan_seeded`]), so the search connects
    /// where the retreat leaves an overhang rather than exploring the narrow space under it. Pushes the
    /// transit.
    pub(super) fn transit_via_retreat(
        &mut self,
        sub: &str,
        pregrasp: &Isometry3<f64>,
        q_pre: &ArmQ,
        gripper: GripperCommand,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let retreat = backed_off(pregrasp, VIA_RETREAT_M);
        let (step_m, step_rad) = (
            self.options.cartesian_step_m * 2.0,
            self.options.cartesian_step_rad,
        );
        let line = cartesian_line(pregrasp, &retreat, step_m, step_rad);
        let back = self
            .chain(sub, PlanSegment::Transit, &line, q_pre)?
            .unwrap_or_default();
        if !back.is_empty() {
            let mut path = vec![self.q];
            path.extend(back.iter().rev().copied());
            path.push(*q_pre);
            if self.path_free(sub, PlanSegment::Transit, &path, None)? {
                self.push(sub, SegmentKind::Transit, path, gripper, None);
                return Ok(());
            }
        }
        self.transit_constrained(
            sub,
            PlanSegment::Transit,
            SegmentKind::Transit,
            q_pre,
            &back,
            gripper,
            None,
            rng,
        )
    }

    /// [`Planner::transit`], keeping a carried object upright when `upright` is
    /// `(tcp_from_object, tolerance_rad)` ([`freespace::plan_constrained`]), or with the goal tree grown
    /// along `goal_branch` first when unconstrained ([`freespace::plan_seeded`]).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn transit_constrained(
        &mut self,
        subtask: &str,
        segment: PlanSegment,
        kind: SegmentKind,
        goal: &ArmQ,
        goal_branch: &[ArmQ],
        gripper: GripperCommand,
        upright: Option<(Isometry3<f64>, f64)>,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let result = self.search(goal, goal_branch, upright, rng);
        let result = match result {
            // An end closer to the environment than the margin (the end of a lift out of a drawer, a
            // pre-grasp beside a wall) is free in the exact geometry, as its segment checked: search
            // there without the margin, and the timed check keeps the path clear.
            Err(FreeSpaceError::StartInCollision | FreeSpaceError::GoalInCollision)
                if self.state.padding_m > 0.0 =>
            {
                self.exact_free_space = true;
                let retried = match self.set_state(subtask, segment) {
                    Ok(()) => Ok(self.search(goal, goal_branch, upright, rng)),
                    Err(f) => Err(f),
                };
                self.exact_free_space = false;
                self.set_state(subtask, segment)?;
                retried?
            }
            r => r,
        };
        match result {
            Ok(p) => {
                self.push(subtask, kind, p.waypoints, gripper, None);
                Ok(())
            }
            Err(FreeSpaceError::Oracle(e)) => Err(self.fault(subtask, segment, e)),
            Err(e) => Err(fail(subtask, segment, free_space_reason(&e))),
        }
    }

    /// RRT-Connect from the current configuration to `goal` under the applied state (see
    /// [`Planner::transit_constrained`]), its checks and time added to the planner's.
    fn search(
        &mut self,
        goal: &ArmQ,
        goal_branch: &[ArmQ],
        upright: Option<(Isometry3<f64>, f64)>,
        rng: &mut ChaCha8Rng,
    ) -> Result<freespace::FreePath, FreeSpaceError<B::Error>> {
        let t = Instant::now();
        let params = self.options.free_space;
        let start = self.q;
        // The sampling box, widened to hold the ends (a start clamped onto a limit stays plannable).
        let bounds = JointBox {
            lower: std::array::from_fn(|i| self.bounds.lower[i].min(start[i]).min(goal[i])),
            upper: std::array::from_fn(|i| self.bounds.upper[i].max(start[i]).max(goal[i])),
        };
        let mut oracle = Oracle {
            backend: &mut *self.backend,
            checks: 0,
            collision_s: 0.0,
            kinematics_s: 0.0,
            upright,
        };
        let result = if upright.is_some() {
            freespace::plan_constrained(&start, goal, &bounds, &mut oracle, rng, &params)
        } else {
            freespace::plan_seeded(
                &start,
                goal,
                goal_branch,
                &bounds,
                &mut oracle,
                rng,
                &params,
            )
        };
        let (checks, coll, kin) = (oracle.checks, oracle.collision_s, oracle.kinematics_s);
        self.checks += checks;
        *self.time_s.entry("collision".into()).or_default() += coll;
        *self.time_s.entry("ik".into()).or_default() += kin;
        *self.time_s.entry("free_space".into()).or_default() +=
            t.elapsed().as_secs_f64() - coll - kin;
        result
    }
}

/// How much further (m) than the pre-grasp the retreat a transit first tries to pass through lies.
const VIA_RETREAT_M: f64 = 0.15;

/// The failure reason of a free-space search that found no path.
fn free_space_reason<E>(e: &FreeSpaceError<E>) -> FailureReason {
    match e {
        FreeSpaceError::StartInCollision => FailureReason::StartInCollision,
        FreeSpaceError::GoalInCollision => FailureReason::GoalInCollision,
        FreeSpaceError::OutOfLimits { .. } => FailureReason::OutOfLimits,
        FreeSpaceError::NoPath { .. } => FailureReason::NoPath,
        FreeSpaceError::Oracle(_) => FailureReason::BackendFault,
    }
}
