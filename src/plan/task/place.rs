//! Place and release: the place descent onto the support, the release's finger opening and the withdrawal
//! after it.

use std::time::Instant;

use nalgebra::{Isometry3, Vector3};

use super::super::freespace::ArmQ;
use super::super::request::TransportStep;
use super::super::trajectory::{GripperCommand, SegmentKind};
use super::cartesian::{backed_off, cartesian_line, lifted};
use super::failure::{fail, faulty, FailureReason, PlanFailure, PlanSegment};
use super::planner::Planner;
use super::port::TaskBackend;
use super::transport::SIDE_APPROACH_MAX_Z;
use crate::robot::FINGERS_OPEN_M;

impl<B: TaskBackend> Planner<'_, B> {
    /// The place descent from `q` (at the pre-place pose) to `place` by sequential IK, checked under the
    /// place state (the object's supports may touch it); the planner's state and configuration are
    /// restored. `Ok(Err)`: `place:ik`, `place:ik_discontinuity` or `place:collision`.
    pub(super) fn place_from(
        &mut self,
        sub: &str,
        q: &ArmQ,
        place: &Isometry3<f64>,
        support: &[String],
        withdraw_m: f64,
    ) -> Result<Result<Vec<ArmQ>, PlanFailure>, PlanFailure> {
        let (q0, state) = (self.q, self.state.clone());
        self.q = *q;
        self.state.touching = support.to_vec();
        self.set_state(sub, PlanSegment::Place)?;
        let mut r = self.route(sub, PlanSegment::Place, &[*place]);
        if let Some(q_place) = r.as_ref().ok().and_then(|d| d.last().copied()) {
            if !self.withdrawal_solves(sub, &q_place, place, withdraw_m)? {
                r = Err(fail(sub, PlanSegment::Withdraw, FailureReason::Ik));
            }
        }
        self.q = q0;
        self.state = state;
        self.set_state(sub, PlanSegment::Transfer)?;
        match r {
            Err(f) if faulty(&f) => Err(f),
            r => Ok(r),
        }
    }

    /// Place descents found from the place pose: its collision-free IK solutions (under the place state,
    /// the supports touching), and from each of the first [`PLACE_FIRST_GOALS`] the Cartesian climb to
    /// `preplace`, reversed; `(pre-place configuration, descent)` pairs. The planner's state and
    /// configuration are restored.
    pub(super) fn descents_to(
        &mut self,
        sub: &str,
        place: &Isometry3<f64>,
        preplace: &Isometry3<f64>,
        support: &[String],
        withdraw_m: f64,
    ) -> Result<Vec<(ArmQ, Vec<ArmQ>)>, PlanFailure> {
        let (q0, state) = (self.q, self.state.clone());
        self.state.touching = support.to_vec();
        self.set_state(sub, PlanSegment::Place)?;
        let places = match self.goal_qs(sub, PlanSegment::Place, place) {
            Ok(qs) => qs,
            Err(f) if faulty(&f) => return Err(f),
            Err(_) => Vec::new(),
        };
        let mut out = Vec::new();
        for q_place in places.into_iter().take(PLACE_FIRST_GOALS) {
            if !self.withdrawal_solves(sub, &q_place, place, withdraw_m)? {
                continue;
            }
            self.q = q_place;
            match self.route(sub, PlanSegment::Place, &[*preplace]) {
                Ok(mut climb) => {
                    climb.reverse();
                    if let Some(q_pre) = climb.first().copied() {
                        out.push((q_pre, climb));
                    }
                }
                Err(f) if faulty(&f) => return Err(f),
                Err(_) => {}
            }
        }
        self.q = q0;
        self.state = state;
        self.set_state(sub, PlanSegment::Transfer)?;
        Ok(out)
    }

    /// Whether the withdrawal after a release at `place` (configuration `q_place`) solves: sequential IK
    /// along the approach axis `withdraw_m` back, or, for a grasp that is not from the side, straight up
    /// (the two withdrawals the release tries). Kinematics only: its collisions are checked under the
    /// release state once the descent is chosen, but a place configuration whose withdrawal leaves the
    /// arm's reach (another IK branch of the same pose does not) is rejected here, where another one can
    /// still be chosen.
    fn withdrawal_solves(
        &mut self,
        sub: &str,
        q_place: &ArmQ,
        place: &Isometry3<f64>,
        withdraw_m: f64,
    ) -> Result<bool, PlanFailure> {
        let (step_m, step_rad) = (
            self.options.cartesian_step_m,
            self.options.cartesian_step_rad,
        );
        let back = cartesian_line(place, &backed_off(place, withdraw_m), step_m, step_rad);
        if self
            .chain(sub, PlanSegment::Withdraw, &back, q_place)?
            .is_ok()
        {
            return Ok(true);
        }
        let approach = place.rotation * Vector3::z();
        if -approach.z < SIDE_APPROACH_MAX_Z {
            return Ok(false);
        }
        let up = cartesian_line(place, &lifted(place, withdraw_m), step_m, step_rad);
        Ok(self
            .chain(sub, PlanSegment::Withdraw, &up, q_place)?
            .is_ok())
    }

    /// The finger opening (m per finger) to release at, under the release state at the current
    /// configuration: fully open when that is free, else the widest of [`RELEASE_CLEARANCES_M`] beyond the
    /// grasp that is (fully open when none is: the withdrawal then reports the collision). Leaves the
    /// opening in the state.
    fn release_fingers(&mut self, sub: &str, grasp_width_m: f64) -> Result<f64, PlanFailure> {
        let options = std::iter::once(FINGERS_OPEN_M).chain(
            RELEASE_CLEARANCES_M
                .iter()
                .map(|c| grasp_width_m / 2.0 + c)
                .filter(|f| *f < FINGERS_OPEN_M),
        );
        for fingers in options {
            self.state.fingers_m = fingers;
            self.set_state(sub, PlanSegment::Withdraw)?;
            let t = Instant::now();
            let free = self
                .backend
                .free(&[self.q])
                .map_err(|e| self.fault(sub, PlanSegment::Withdraw, e))?;
            self.add_time("collision", t);
            self.checks += 1;
            if free.first().copied().unwrap_or(false) {
                return Ok(fingers);
            }
        }
        self.state.fingers_m = FINGERS_OPEN_M;
        Ok(FINGERS_OPEN_M)
    }

    /// Releases the object at `place` (it stays at its goal) and withdraws: the fingers open fully, or (a
    /// finger beside a wall, as a cup placed close to a drawer's side) only as far as is free; the
    /// withdrawal goes along the approach axis, or for a tilted top-down grasp straight up when that is
    /// blocked. Pushes the release's hold and the withdrawal.
    pub(super) fn release(
        &mut self,
        step: &TransportStep,
        place: &Isometry3<f64>,
    ) -> Result<(), PlanFailure> {
        let sub = step.subtask.as_str();
        let place = *place;
        let place_state = self.state.clone();
        self.state.attached = None;
        self.state
            .poses
            .insert(step.object.clone(), step.world_from_object_goal);
        self.state.touching = vec![];
        self.state.allowed = vec![step.object.clone()];
        let fingers = self.release_fingers(sub, step.grasp_width_m)?;
        let open = if fingers >= FINGERS_OPEN_M {
            GripperCommand::Open
        } else {
            GripperCommand::Width {
                width_m: 2.0 * fingers,
            }
        };
        let release_state = std::mem::replace(&mut self.state, place_state);
        self.hold(sub, open);
        self.state = release_state;
        self.set_state(sub, PlanSegment::Withdraw)?;
        // Along the approach axis; for a tilted top-down grasp, straight up when that is blocked.
        let withdraw = backed_off(&place, step.withdraw_m);
        let path = match self.route(sub, PlanSegment::Withdraw, &[withdraw]) {
            Ok(path) => path,
            Err(f) if faulty(&f) => return Err(f),
            Err(f) => {
                let approach = place.rotation * Vector3::z();
                if -approach.z < SIDE_APPROACH_MAX_Z {
                    return Err(f);
                }
                self.route(
                    sub,
                    PlanSegment::Withdraw,
                    &[lifted(&place, step.withdraw_m)],
                )
                .map_err(|g| if faulty(&g) { g } else { f })?
            }
        };
        self.push(sub, SegmentKind::Withdraw, path, open, None);
        self.state.allowed = vec![];
        Ok(())
    }
}

/// How many place-pose solutions a goal-first place descent climbs from.
const PLACE_FIRST_GOALS: usize = 4;

/// Finger clearances (m per finger) beyond the grasp tried for a release when opening fully collides,
/// widest first; the closed command squeezed 5 mm per finger inside the grasp, so each releases.
const RELEASE_CLEARANCES_M: [f64; 3] = [0.01, 0.005, 0.002];
