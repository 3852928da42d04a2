//! Trajectory metrics of a timed plan: joint-space path length (rad), TCP path length (m) and maximum
//! joint jerk (rad/s³). Generation records them per attempt; the studies report them per plan.
//!
//! Definitions:
//! - joint path length: the sum over consecutive samples of the Euclidean norm of the joint change;
//! - TCP path length: the sum of the distances between consecutive `world_from_tcp` positions;
//! - maximum jerk: the largest `|qdd[k+1] - qdd[k]| / dt` over joints and samples.

use nalgebra::Isometry3;

use super::trajectory::JointTrajectory;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::trajectory::{GripperCommand, SegmentKind, TrajectorySample};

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
}
