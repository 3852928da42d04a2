//! Transports: pick (pre-grasp, approach, close, lift), transfer, place, release and withdraw one object,
//! over the goal set of its grasps; the transit to the pre-grasp is planned last.

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand_chacha::ChaCha8Rng;

use super::super::freespace::ArmQ;
use super::super::request::{GraspOption, TransportStep};
use super::super::trajectory::{GripperCommand, SegmentKind};
use super::cartesian::{backed_off, lifted};
use super::failure::{fail, faulty, is_fault, FailureReason, PlanFailure, PlanSegment};
use super::planner::Planner;
use super::port::{TaskBackend, WorldState};
use crate::robot::{FINGERS_OPEN_M, HAND_TO_TCP_M};

impl<B: TaskBackend> Planner<'_, B> {
    /// Plans a transport with its sampled grasp, then with each grasp of its goal set in turn (the
    /// planner's state restored between tries) until one plans completely; when none does, the failure of
    /// the try that got furthest (most segments planned) is reported.
    pub(super) fn transport_goal_set(
        &mut self,
        step: &TransportStep,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), PlanFailure> {
        let (q, n, state) = (self.q, self.segments.len(), self.state.clone());
        let mut first = None;
        // Each grasp, then the same grasp turned half a turn about the approach axis (the fingers
        // swapped: the same contacts for a symmetric parallel gripper, but another wrist roll, which
        // is often what reaches a placement at the edge of the workspace).
        let options: Vec<GraspOption> = std::iter::once(GraspOption {
            object_from_gripper: step.object_from_gripper,
            grasp_width_m: step.grasp_width_m,
        })
        .chain(step.alternative_grasps.iter().copied())
        .flat_map(|g| [g, flipped(&g)])
        .collect();
        let clearance = self.options.place_clearance_m;
        let place_of = |g: &GraspOption| {
            lifted(
                &(step.world_from_object_goal * g.object_from_gripper),
                clearance,
            )
        };
        for (k, option) in options.iter().enumerate() {
            // After the sampled grasp, a grasp is tried only if its grasp and place poses both have an
            // IK solution: an unreachable placement would otherwise fail only after the transfer.
            if k > 0 {
                let grasp = step.world_from_object_start * option.object_from_gripper;
                if !self.reachable(&step.subtask, PlanSegment::Grasp, &grasp)?
                    || !self.reachable(&step.subtask, PlanSegment::Place, &place_of(option))?
                {
                    if first.is_none() {
                        first = Some((
                            0,
                            fail(&step.subtask, PlanSegment::Place, FailureReason::Ik),
                        ));
                    }
                    continue;
                }
            }
            let mut tried = step.clone();
            tried.object_from_gripper = option.object_from_gripper;
            tried.grasp_width_m = option.grasp_width_m;
            match self.transport(&tried, rng) {
                Ok(()) => return Ok(()),
                Err(f) if faulty(&f) => return Err(f),
                Err(f) => {
                    // Keep the failure of the try that got furthest (most segments planned).
                    let depth = self.segments.len() - n;
                    if first.as_ref().is_none_or(|(d, _)| depth > *d) {
                        first = Some((depth, f));
                    }
                    self.q = q;
                    self.segments.truncate(n);
                    self.state = state.clone();
                }
            }
        }
        Err(first
            .map(|(_, f)| f)
            .unwrap_or_else(|| fail(&step.subtask, PlanSegment::Grasp, FailureReason::NoGrasp)))
    }

    /// Plans one transport with the step's grasp: the pre-grasp IK, then approach, close, lift,
    /// transfer, place, release and withdrawal from the pre-grasp, then the transit to the pre-grasp
    /// (inserted before the approach). Pushes the segments.
    fn transport(&mut self, step: &TransportStep, rng: &mut ChaCha8Rng) -> Result<(), PlanFailure> {
        let sub = step.subtask.as_str();
        let o = &self.options;
        let (pregrasp_m, clearance) = (o.pregrasp_m, o.place_clearance_m);
        let grasp = step.world_from_object_start * step.object_from_gripper;
        let pregrasp = backed_off(&grasp, pregrasp_m);
        let open = GripperCommand::Open;
        let width = (step.grasp_width_m - CLOSE_SQUEEZE_M).max(0.0);
        let closed = GripperCommand::Width { width_m: width };
        // Transit to the pre-grasp.
        self.state.fingers_m = FINGERS_OPEN_M;
        self.state.attached = None;
        self.state.allowed = vec![];
        self.set_state(sub, PlanSegment::Transit)?;
        // The pre-grasp at the configured retreat, else closer (at the edge of the workspace the full
        // retreat can be out of reach or blocked while a shorter one is not).
        let mut q_pre = self.goal_q(sub, PlanSegment::Pregrasp, &pregrasp);
        for shorter in PREGRASP_FALLBACK_M {
            if q_pre.is_ok() || shorter >= pregrasp_m || is_fault(&q_pre) {
                continue;
            }
            if let Ok(q) = self.goal_q(sub, PlanSegment::Pregrasp, &backed_off(&grasp, shorter)) {
                q_pre = Ok(q);
            }
        }
        let q_pre = q_pre?;
        // The rest of the transport (approach, close, lift, transfer, place, release, withdraw) is planned
        // from the pre-grasp first: it fails more often and costs less than a search; the transit to the
        // pre-grasp is planned last and inserted before it.
        let (start_q, transit_at) = (self.q, self.segments.len());
        self.q = q_pre;
        // Approach: the fingers may touch the object.
        self.state.allowed = vec![step.object.clone()];
        self.set_state(sub, PlanSegment::Grasp)?;
        self.cartesian(sub, PlanSegment::Grasp, SegmentKind::Grasp, &grasp, open)?;
        self.hold(sub, GripperCommand::Close);
        // Attach: the object moves with the hand; its supports may touch it while lifting.
        let hand_from_tcp = Isometry3::translation(0.0, 0.0, HAND_TO_TCP_M);
        let tcp_from_object = step.object_from_gripper.inverse();
        self.state.fingers_m = (step.grasp_width_m / 2.0).clamp(0.0, FINGERS_OPEN_M);
        self.state.attached = Some((step.object.clone(), hand_from_tcp * tcp_from_object));
        self.state.allowed = vec![];
        self.state.touching = step.support.clone();
        self.set_state(sub, PlanSegment::Lift)?;
        let lift = self.lift(sub, &grasp, step.lift_m, closed)?;
        // The transit from the start to the pre-grasp is planned last, under the state before the pick.
        let transit_state = WorldState {
            fingers_m: FINGERS_OPEN_M,
            attached: None,
            allowed: vec![],
            touching: vec![],
            ..self.state.clone()
        };
        // Transfer without supports touching.
        self.state.touching = vec![];
        self.set_state(sub, PlanSegment::Transfer)?;
        let place = lifted(
            &(step.world_from_object_goal * step.object_from_gripper),
            clearance,
        );
        let preplace = lifted(&place, step.lift_m);
        let tol = step.upright_tolerance_rad;
        let (transfer, descent) = self.transfer(
            step,
            &lift,
            &place,
            &preplace,
            &tcp_from_object,
            closed,
            rng,
        )?;
        self.push(sub, SegmentKind::Transfer, transfer, closed, None);
        if let Some(seg) = self.segments.last_mut() {
            seg.upright = tol.map(|t| (tcp_from_object, t));
        }
        // Place onto the support (the descent was checked under this state).
        self.state.touching = step.support.clone();
        self.set_state(sub, PlanSegment::Place)?;
        self.push(sub, SegmentKind::Place, descent, closed, None);
        self.release(step, &place)?;
        // Now the transit from the start to the pre-grasp, inserted before the approach.
        let (end_q, end_state) = (self.q, std::mem::replace(&mut self.state, transit_state));
        self.set_state(sub, PlanSegment::Transit)?;
        self.q = start_q;
        let transit = self.transit_via_retreat(sub, &pregrasp, &q_pre, GripperCommand::Open, rng);
        self.q = end_q;
        self.state = end_state;
        transit?;
        if let Some(seg) = self.segments.pop() {
            self.segments.insert(transit_at, seg);
        }
        Ok(())
    }

    /// Lifts the grasped object `lift_m` straight up; when that is blocked or out of reach and the grasp
    /// approaches from the side (an overhang above the object), raises it just off its support, slides it
    /// out against the approach direction, then lifts. Returns the TCP pose at the end of the lift.
    fn lift(
        &mut self,
        sub: &str,
        grasp: &Isometry3<f64>,
        lift_m: f64,
        gripper: GripperCommand,
    ) -> Result<Isometry3<f64>, PlanFailure> {
        let straight = lifted(grasp, lift_m);
        let first = match self.route(sub, PlanSegment::Lift, &[straight]) {
            Ok(path) if self.clear_of_supports(sub, &path)? => {
                self.push(sub, SegmentKind::Lift, path, gripper, None);
                return Ok(straight);
            }
            Ok(_) => self.collision(sub, PlanSegment::Lift),
            Err(f) if faulty(&f) => return Err(f),
            Err(f) => f,
        };
        let approach = grasp.rotation * Vector3::z();
        let Some(back) = Vector3::new(-approach.x, -approach.y, 0.0).try_normalize(1e-9) else {
            return Err(first);
        };
        if approach.z.abs() > SIDE_APPROACH_MAX_Z {
            return Err(first);
        }
        let off = lifted(grasp, LIFT_OFF_SUPPORT_M);
        // Slide directions: straight back, then sideways (an object deep under an overhang, grasped from
        // the robot's side, cannot come back toward the base), then back and sideways.
        let side = Vector3::new(-back.y, back.x, 0.0);
        let diagonal = |s: f64| (back + side * s).normalize();
        let slides: Vec<Vector3<f64>> = EXTRACT_M
            .iter()
            .map(|d| back * *d)
            .chain(EXTRACT_M.iter().flat_map(|d| [side * *d, -side * *d]))
            .chain(
                EXTRACT_M
                    .iter()
                    .flat_map(|d| [diagonal(1.0) * *d, diagonal(-1.0) * *d]),
            )
            .collect();
        for slide in slides {
            let out = Isometry3::from_parts(
                Translation3::from(off.translation.vector + slide),
                off.rotation,
            );
            let up = lifted(&out, lift_m - LIFT_OFF_SUPPORT_M);
            match self.route(sub, PlanSegment::Lift, &[off, out, up]) {
                Ok(path) if self.clear_of_supports(sub, &path)? => {
                    self.push(sub, SegmentKind::Lift, path, gripper, None);
                    return Ok(up);
                }
                Ok(_) => {}
                Err(f) if faulty(&f) => return Err(f),
                Err(_) => {}
            }
        }
        Err(first)
    }

    /// Whether a lift's last configuration is free with no support allowed to touch (the transfer's
    /// state: a lift that ends within the touching depth of an overhang would leave the transfer no
    /// collision-free start). The state is restored.
    fn clear_of_supports(&mut self, sub: &str, path: &[ArmQ]) -> Result<bool, PlanFailure> {
        let Some(end) = path.last().copied() else {
            return Ok(true);
        };
        if self.state.touching.is_empty() {
            return Ok(true);
        }
        let touching = std::mem::take(&mut self.state.touching);
        self.set_state(sub, PlanSegment::Lift)?;
        let t = Instant::now();
        let free = self.backend.free(&[end]);
        self.add_time("collision", t);
        self.checks += 1;
        self.state.touching = touching;
        let free = free.map_err(|e| self.fault(sub, PlanSegment::Lift, e))?;
        self.set_state(sub, PlanSegment::Lift)?;
        if free.first() == Some(&false) {
            self.last_collision = Some(end);
            return Ok(false);
        }
        Ok(true)
    }
}

/// `g` turned half a turn about the TCP's approach axis (z): the fingers swapped.
fn flipped(g: &GraspOption) -> GraspOption {
    GraspOption {
        object_from_gripper: g.object_from_gripper
            * Isometry3::rotation(Vector3::z() * std::f64::consts::PI),
        grasp_width_m: g.grasp_width_m,
    }
}

/// How much narrower (m) than the grasp width the gripper is commanded once closed (a squeeze of half
/// that per finger keeps the force grasp on).
const CLOSE_SQUEEZE_M: f64 = 0.01;
/// Shorter pre-grasp retreats (m) tried when the configured one has no collision-free IK solution.
const PREGRASP_FALLBACK_M: [f64; 2] = [0.07, 0.05];

/// A grasp approaches from the side when its approach axis's |z| is at most this.
pub(super) const SIDE_APPROACH_MAX_Z: f64 = 0.7;

/// How far (m) a side-grasped object is raised off its support before it is slid out.
const LIFT_OFF_SUPPORT_M: f64 = 0.015;
/// How far (m) a side-grasped object is slid out against the approach before it is lifted, in order.
const EXTRACT_M: [f64; 4] = [0.10, 0.16, 0.22, 0.28];

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;

    #[test]
    fn a_flipped_grasp_keeps_the_tcp_and_approach_and_swaps_the_fingers() {
        let g = GraspOption {
            object_from_gripper: Isometry3::from_parts(
                Translation3::new(0.01, -0.02, 0.05),
                UnitQuaternion::from_euler_angles(0.3, -1.2, 0.7),
            ),
            grasp_width_m: 0.06,
        };
        let f = flipped(&g);
        let (a, b) = (g.object_from_gripper, f.object_from_gripper);
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
        assert!((a.rotation * Vector3::z() - b.rotation * Vector3::z()).norm() < 1e-12);
        assert!((a.rotation * Vector3::y() + b.rotation * Vector3::y()).norm() < 1e-12);
        assert!(
            (flipped(&f)
                .object_from_gripper
                .rotation
                .angle_to(&a.rotation))
            .abs()
                < 1e-9
        );
        assert_eq!(f.grasp_width_m, g.grasp_width_m);
    }
}
