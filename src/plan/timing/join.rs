//! Joining timed parts into one trajectory, with ruckig transitions where two parts do not meet.

use super::super::limits::{JointLimits, JointVector};
use super::super::trajectory::{JointTrajectory, SegmentKind, TrajectorySample};
use super::ruckig::{ruckig_segment, RuckigOptions};
use super::{checked, JointState, TimingError};

/// How close (rad, rad/s) the end of one part and the start of the next must be to join without a
/// transition.
pub const JOIN_TOLERANCE: f64 = 1e-9;

fn state_of(sample: &TrajectorySample) -> JointState {
    JointState {
        q: sample.q,
        qd: sample.qd,
        qdd: sample.qdd,
    }
}

fn states_meet(a: &TrajectorySample, b: &TrajectorySample) -> bool {
    let close = |x: &JointVector, y: &JointVector| {
        x.iter()
            .zip(y)
            .all(|(p, q)| (p - q).abs() <= JOIN_TOLERANCE)
    };
    close(&a.q, &b.q) && close(&a.qd, &b.qd)
}

/// Joins timed parts (toppra interaction segments, ruckig transits, holds) into one trajectory. Where a
/// part does not start in the state the previous one ends in (positions or velocities differ by more than
/// [`JOIN_TOLERANCE`]), a jerk-limited ruckig transition ([`ruckig_segment`], labelled
/// [`SegmentKind::Transit`], carrying the previous part's last gripper command) is inserted. The joined
/// trajectory is checked as a whole (a junction can break the jerk limit even when each part passes).
///
/// Errors: [`TimingError::NoWaypoints`] when there is no sample at all, the errors of [`ruckig_segment`],
/// and [`TimingError::CheckFailed`] for the joined trajectory.
pub fn join_segments(
    parts: &[JointTrajectory],
    limits: &JointLimits,
    options: &RuckigOptions,
) -> Result<JointTrajectory, TimingError> {
    let mut joined = JointTrajectory::default();
    for part in parts.iter().filter(|p| !p.is_empty()) {
        if let (Some(end), Some(start)) = (joined.last(), part.first()) {
            if !states_meet(end, start) {
                let transition_options = RuckigOptions {
                    gripper: end.gripper,
                    segment: Some(SegmentKind::Transit),
                    ..*options
                };
                let transition = ruckig_segment(
                    &state_of(end),
                    &state_of(start),
                    limits,
                    &transition_options,
                )?;
                joined.append(&transition);
            }
        }
        joined.append(part);
    }
    if joined.is_empty() {
        return Err(TimingError::NoWaypoints);
    }
    checked(joined, limits, &options.check)
}
