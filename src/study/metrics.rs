//! Planning-quality metrics of one complete-task plan: joint-space path length (rad), TCP path length
//! (m), duration (s), minimum robot clearance over the free-space segments (m, Drake's checker) and
//! maximum joint jerk (rad/s³). Shared by the grasp study and the modes study.
//!
//! Definitions (all on the timed trajectory unless said otherwise):
//! - joint path length: the sum over consecutive samples of the Euclidean norm of the joint change;
//! - TCP path length: the sum of the distances between consecutive `world_from_tcp` positions;
//! - minimum clearance: the smallest robot clearance (carried object included) at configurations spaced
//!   at most [`CLEARANCE_STEP_M`] of robot motion apart along the transit and transfer segments, each under
//!   the world state it was planned in, capped at [`CLEARANCE_INFLUENCE_M`]; the interaction segments
//!   (grasp, lift, place, withdraw, push) touch on purpose and are left out;
//! - maximum jerk: the largest `|qdd[k+1] - qdd[k]| / dt` over joints and samples.

use nalgebra::Isometry3;
use serde::Serialize;

use crate::plan::freespace::{self, ArmQ};
use crate::plan::request::PlanRequest;
use crate::plan::task::{PlannedSegment, TaskBackend, TaskPlan};
use crate::plan::trajectory::{JointTrajectory, SegmentKind};

/// Robot motion (m, swept bound) between two configurations whose clearance is evaluated.
pub const CLEARANCE_STEP_M: f64 = 0.02;
/// Clearances larger than this (m) are reported as this value.
pub const CLEARANCE_INFLUENCE_M: f64 = 0.10;

/// The metrics of one plan (units in the names).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanMetrics {
    pub joint_path_rad: f64,
    pub tcp_path_m: f64,
    pub duration_s: f64,
    /// `None` when the backend has no distance queries or the plan has no free-space segment.
    pub min_clearance_m: Option<f64>,
    pub max_jerk_rad_s3: f64,
}

/// Why metrics could not be computed.
#[derive(Debug, thiserror::Error)]
#[error("metrics of candidate {candidate}: {what}: {message}")]
pub struct MetricsError {
    pub candidate: usize,
    pub what: &'static str,
    pub message: String,
}

/// The sum of joint-space Euclidean steps between consecutive samples, rad.
pub fn joint_path_length_rad(trajectory: &JointTrajectory) -> f64 {
    trajectory
        .samples
        .windows(2)
        .map(|w| {
            (0..7)
                .map(|i| (w[1].q[i] - w[0].q[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

/// The length of the polyline through the poses' positions, m.
pub fn tcp_path_length_m(world_from_tcp: &[Isometry3<f64>]) -> f64 {
    world_from_tcp
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum()
}

/// The largest finite-difference joint jerk, rad/s³ (0 for fewer than two samples).
pub fn max_jerk_rad_s3(trajectory: &JointTrajectory) -> f64 {
    trajectory
        .samples
        .windows(2)
        .filter_map(|w| {
            let dt = w[1].time_s - w[0].time_s;
            (dt > 1e-9).then(|| {
                (0..7)
                    .map(|i| ((w[1].qdd[i] - w[0].qdd[i]) / dt).abs())
                    .fold(0.0, f64::max)
            })
        })
        .fold(0.0, f64::max)
}

/// The configurations whose clearance is evaluated, per free-space (transit or transfer) segment: each
/// segment's waypoints densified to at most `step_m` of robot motion apart.
pub fn clearance_samples(segments: &[PlannedSegment], step_m: f64) -> Vec<(usize, Vec<ArmQ>)> {
    segments
        .iter()
        .enumerate()
        .filter(|(_, s)| matches!(s.kind, SegmentKind::Transit | SegmentKind::Transfer))
        .filter_map(|(k, s)| {
            let mut qs: Vec<ArmQ> = s.path.first().copied().into_iter().collect();
            for w in s.path.windows(2) {
                qs.extend(freespace::interpolate(&w[0], &w[1], step_m));
            }
            (!qs.is_empty()).then_some((k, qs))
        })
        .collect()
}

/// The metrics of `plan`, planned for `request`. Opens the request's planning world (layout) and sets each
/// free-space segment's state for the clearance queries.
///
/// Errors: a backend fault while opening the world, setting a state, or querying FK or clearance.
pub fn plan_metrics<B: TaskBackend>(
    backend: &mut B,
    request: &PlanRequest,
    plan: &TaskPlan,
) -> Result<PlanMetrics, MetricsError> {
    let err = |what: &'static str| {
        move |e: B::Error| MetricsError {
            candidate: request.candidate,
            what,
            message: e.to_string(),
        }
    };
    let trajectory = &plan.trajectory;
    let qs: Vec<ArmQ> = trajectory.samples.iter().map(|s| s.q).collect();
    let poses = backend.tcp(&qs).map_err(err("end-effector poses"))?;
    backend.open(request).map_err(err("planning world"))?;
    let mut min_clearance: Option<f64> = None;
    for (k, samples) in clearance_samples(&plan.segments, CLEARANCE_STEP_M) {
        let Some(segment) = plan.segments.get(k) else {
            continue;
        };
        // The exact geometry: the segment was planned with a margin from the environment.
        let exact = crate::plan::task::WorldState {
            padding_m: 0.0,
            ..segment.state.clone()
        };
        backend.set_state(&exact).map_err(err("segment state"))?;
        if let Some(c) = backend
            .min_clearance(&samples, CLEARANCE_INFLUENCE_M)
            .map_err(err("clearance"))?
        {
            min_clearance = Some(min_clearance.map_or(c, |m| m.min(c)));
        }
    }
    Ok(PlanMetrics {
        joint_path_rad: joint_path_length_rad(trajectory),
        tcp_path_m: tcp_path_length_m(&poses),
        duration_s: trajectory.duration_s(),
        min_clearance_m: min_clearance,
        max_jerk_rad_s3: max_jerk_rad_s3(trajectory),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::task::WorldState;
    use crate::plan::trajectory::{GripperCommand, TrajectorySample};

    /// Joint 1 follows q = t³ (jerk 6 rad/s³) for one second at dt = 0.01 s.
    fn cubic() -> JointTrajectory {
        JointTrajectory::new(
            (0..=100)
                .map(|k| {
                    let t = k as f64 * 0.01;
                    let mut q = [0.0; 7];
                    let mut qd = [0.0; 7];
                    let mut qdd = [0.0; 7];
                    q[0] = t.powi(3);
                    qd[0] = 3.0 * t * t;
                    qdd[0] = 6.0 * t;
                    TrajectorySample {
                        time_s: t,
                        q,
                        qd,
                        qdd,
                        gripper: GripperCommand::Open,
                        segment: Some(SegmentKind::Transit),
                    }
                })
                .collect(),
        )
    }

    #[test]
    fn metrics_of_a_synthetic_cubic() {
        let t = cubic();
        // A monotone single-joint motion: the path length is the end value.
        assert!((joint_path_length_rad(&t) - 1.0).abs() < 1e-9);
        assert!((max_jerk_rad_s3(&t) - 6.0).abs() < 1e-6);
        assert!((t.duration_s() - 1.0).abs() < 1e-12);
        let poses: Vec<Isometry3<f64>> = (0..=4)
            .map(|k| Isometry3::translation(0.1 * k as f64, 0.0, 0.3))
            .collect();
        assert!((tcp_path_length_m(&poses) - 0.4).abs() < 1e-12);
        assert_eq!(tcp_path_length_m(&poses[..1]), 0.0);
        assert_eq!(max_jerk_rad_s3(&JointTrajectory::new(vec![])), 0.0);
    }

    #[test]
    fn clearance_is_sampled_on_free_space_segments_only() {
        let seg = |kind, path: Vec<ArmQ>| PlannedSegment {
            subtask: "s".into(),
            kind,
            path,
            gripper: GripperCommand::Open,
            attached: None,
            moving_joint: None,
            state: WorldState::default(),
            upright: None,
        };
        let mut b = [0.0; 7];
        b[6] = 0.5; // joint 7 sweeps 0.3 m/rad: 0.15 m at 2 cm -> 8 steps
        let segments = vec![
            seg(SegmentKind::Transit, vec![[0.0; 7], b]),
            seg(SegmentKind::Grasp, vec![b, [0.0; 7]]),
            seg(SegmentKind::Transfer, vec![b]),
            seg(SegmentKind::Hold, vec![b]),
        ];
        let s = clearance_samples(&segments, 0.02);
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].0, 0);
        assert_eq!(s[0].1.len(), 1 + 8);
        assert_eq!(s[0].1.last(), Some(&b));
        assert_eq!(s[1], (2, vec![b]));
    }
}
