//! Jerk-limited segments with ruckig (the pure-Rust `rsruckig`): state to state, rest to rest along a
//! straight joint-space edge, and stops.

use rsruckig::prelude::{
    ControlInterface, DurationDiscretization, InputParameter, Ruckig, RuckigResult,
    ThrowErrorHandler, Trajectory,
};
use serde::Serialize;

use super::super::check::CheckOptions;
use super::super::limits::{JointLimits, JointVector};
use super::super::trajectory::{GripperCommand, JointTrajectory, SegmentKind, TrajectorySample};
use super::{check_dt, check_in_limits, checked, JointState, TimingError};
use crate::robot::ARM_DOF;

/// Options of the ruckig segments.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RuckigOptions {
    /// Sampling period, s; the duration is rounded up to a whole number of periods. Default 0.01.
    pub dt: f64,
    /// What the checker checks. Default: everything.
    pub check: CheckOptions,
    /// The gripper command of every sample. Default `Open`.
    pub gripper: GripperCommand,
    /// The segment label of every sample. Default none.
    pub segment: Option<SegmentKind>,
}

impl Default for RuckigOptions {
    fn default() -> Self {
        Self {
            dt: 0.01,
            check: CheckOptions::default(),
            gripper: GripperCommand::Open,
            segment: None,
        }
    }
}

fn fill<const N: usize>(
    target: &mut rsruckig::prelude::DataArrayOrVec<f64, N>,
    values: &JointVector,
) {
    for (t, v) in target.iter_mut().zip(values) {
        *t = *v;
    }
}

fn ruckig_input(from: &JointState, limits: &JointLimits) -> InputParameter<ARM_DOF> {
    let mut input = InputParameter::<ARM_DOF>::new(None);
    fill(&mut input.current_position, &from.q);
    fill(&mut input.current_velocity, &from.qd);
    fill(&mut input.current_acceleration, &from.qdd);
    fill(&mut input.max_velocity, &limits.velocity);
    fill(&mut input.max_acceleration, &limits.acceleration);
    fill(&mut input.max_jerk, &limits.jerk);
    let mut lo = rsruckig::prelude::DataArrayOrVec::<f64, ARM_DOF>::new(None, 0.0);
    let mut hi = rsruckig::prelude::DataArrayOrVec::<f64, ARM_DOF>::new(None, 0.0);
    fill(&mut lo, &limits.position_min);
    fill(&mut hi, &limits.position_max);
    input.min_position = Some(lo);
    input.max_position = Some(hi);
    // A duration of whole control cycles, so that the samples at i * dt end exactly on the target.
    input.duration_discretization = DurationDiscretization::Discrete;
    input
}

/// Computes a ruckig trajectory for `input` (time-synchronised over all its degrees of freedom).
fn ruckig_calculate<const N: usize>(
    input: &InputParameter<N>,
    dt: f64,
) -> Result<Trajectory<N>, TimingError> {
    let mut otg = Ruckig::<N, ThrowErrorHandler>::new(None, dt);
    let mut trajectory = Trajectory::<N>::new(None);
    let result = otg
        .calculate(input, &mut trajectory)
        .map_err(|e| TimingError::Ruckig {
            message: e.to_string(),
        })?;
    match result {
        RuckigResult::Working | RuckigResult::Finished => Ok(trajectory),
        other => Err(TimingError::Ruckig {
            message: format!("no trajectory: {other:?}"),
        }),
    }
}

/// A ruckig trajectory's positions, velocities and accelerations at `time_s`.
fn state_at<const N: usize>(
    trajectory: &Trajectory<N>,
    time_s: f64,
) -> ([f64; N], [f64; N], [f64; N]) {
    let mut pos = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    let mut vel = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    let mut acc = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    trajectory.at_time(
        time_s,
        &mut Some(&mut pos),
        &mut Some(&mut vel),
        &mut Some(&mut acc),
        &mut None,
        &mut None,
    );
    let to_array = |d: &rsruckig::prelude::DataArrayOrVec<f64, N>| {
        let mut out = [0.0; N];
        for (o, v) in out.iter_mut().zip(d.iter()) {
            *o = *v;
        }
        out
    };
    (to_array(&pos), to_array(&vel), to_array(&acc))
}

/// Samples a ruckig trajectory at `i * dt`, `i = 0..=round(duration / dt)`; the last sample is replaced by
/// `end` when given (the exact target; ruckig reaches it up to rounding).
fn sample_ruckig(
    trajectory: &Trajectory<ARM_DOF>,
    dt: f64,
    end: Option<&JointState>,
    options: &RuckigOptions,
) -> JointTrajectory {
    sample_mapped(trajectory, dt, end, options, |state| state)
}

/// [`sample_ruckig`] for a trajectory of any `N` degrees of freedom whose states `map` turns into joint
/// states `(q, qd, qdd)`.
fn sample_mapped<const N: usize>(
    trajectory: &Trajectory<N>,
    dt: f64,
    end: Option<&JointState>,
    options: &RuckigOptions,
    map: impl Fn(([f64; N], [f64; N], [f64; N])) -> (JointVector, JointVector, JointVector),
) -> JointTrajectory {
    let duration = trajectory.get_duration();
    let n = (duration / dt).round().max(0.0) as usize;
    let samples = (0..=n)
        .map(|i| {
            let time_s = i as f64 * dt;
            let (q, qd, qdd) = match end {
                Some(end) if i == n => (end.q, end.qd, end.qdd),
                _ => map(state_at(trajectory, time_s.min(duration))),
            };
            TrajectorySample {
                time_s,
                q,
                qd,
                qdd,
                gripper: options.gripper,
                segment: options.segment,
            }
        })
        .collect();
    JointTrajectory::new(samples)
}

/// A jerk-limited, time-optimal, joint-synchronised trajectory from state `from` to state `to` under all
/// of `limits` (positions included), sampled every `options.dt` and checked. Both states must lie within
/// the position limits; their velocities and accelerations within the limits ruckig can reach.
///
/// Errors: [`TimingError::WaypointOutOfLimits`] (index 0 = `from`, 1 = `to`), [`TimingError::InvalidOption`],
/// [`TimingError::Limits`], [`TimingError::Ruckig`], [`TimingError::CheckFailed`].
pub fn ruckig_segment(
    from: &JointState,
    to: &JointState,
    limits: &JointLimits,
    options: &RuckigOptions,
) -> Result<JointTrajectory, TimingError> {
    limits.validate()?;
    check_dt(options.dt)?;
    check_in_limits(limits, 0, &from.q)?;
    check_in_limits(limits, 1, &to.q)?;
    let mut input = ruckig_input(from, limits);
    fill(&mut input.target_position, &to.q);
    fill(&mut input.target_velocity, &to.qd);
    fill(&mut input.target_acceleration, &to.qdd);
    let trajectory = ruckig_calculate(&input, options.dt)?;
    checked(
        sample_ruckig(&trajectory, options.dt, Some(to), options),
        limits,
        &options.check,
    )
}

/// A jerk-limited, time-optimal motion from rest at `from` to rest at `to` exactly along the straight
/// joint-space edge between them (the edge the collision checker checked), sampled every `options.dt`
/// and checked: a one-dimensional ruckig profile of the edge's parameter `s` from 0 to 1, under the
/// tightest of the joints' limits divided by their share of the edge, mapped back as
/// `q = from + s (to - from)`. (Ruckig's own phase synchronisation over the seven joints is not always
/// achieved: it falls back to time synchronisation, whose motion leaves the checked edge.)
///
/// Errors: as [`ruckig_segment`].
pub fn ruckig_rest_to_rest(
    from: &JointVector,
    to: &JointVector,
    limits: &JointLimits,
    options: &RuckigOptions,
) -> Result<JointTrajectory, TimingError> {
    limits.validate()?;
    check_dt(options.dt)?;
    check_in_limits(limits, 0, from)?;
    check_in_limits(limits, 1, to)?;
    let delta: JointVector = std::array::from_fn(|i| to[i] - from[i]);
    let along = |limit: &JointVector| {
        delta
            .iter()
            .zip(limit)
            .filter(|(d, _)| d.abs() > 0.0)
            .map(|(d, l)| l / d.abs())
            .fold(f64::INFINITY, f64::min)
    };
    let end = JointState::at_rest(*to);
    let vmax = along(&limits.velocity);
    if !vmax.is_finite() {
        // No motion: one sample at rest.
        let at_rest = TrajectorySample {
            time_s: 0.0,
            q: end.q,
            qd: end.qd,
            qdd: end.qdd,
            gripper: options.gripper,
            segment: options.segment,
        };
        return checked(JointTrajectory::new(vec![at_rest]), limits, &options.check);
    }
    let mut input = InputParameter::<1>::new(None);
    input.current_position[0] = 0.0;
    input.target_position[0] = 1.0;
    input.max_velocity[0] = vmax;
    input.max_acceleration[0] = along(&limits.acceleration);
    input.max_jerk[0] = along(&limits.jerk);
    input.duration_discretization = DurationDiscretization::Discrete;
    let trajectory = ruckig_calculate(&input, options.dt)?;
    // The exact target at rest ends the samples (ruckig reaches it up to rounding).
    let sampled = sample_mapped(
        &trajectory,
        options.dt,
        Some(&end),
        options,
        |([s], [sd], [sdd])| {
            (
                std::array::from_fn(|i| from[i] + s * delta[i]),
                std::array::from_fn(|i| sd * delta[i]),
                std::array::from_fn(|i| sdd * delta[i]),
            )
        },
    );
    checked(sampled, limits, &options.check)
}

/// Brings a moving state to rest as fast as the velocity, acceleration and jerk limits allow (ruckig's
/// velocity interface: target velocity and acceleration zero, wherever the joints stop), sampled and
/// checked. For a smooth stop at the end of a segment that does not end at rest.
///
/// Errors: as [`ruckig_segment`].
pub fn ruckig_stop(
    from: &JointState,
    limits: &JointLimits,
    options: &RuckigOptions,
) -> Result<JointTrajectory, TimingError> {
    limits.validate()?;
    check_dt(options.dt)?;
    check_in_limits(limits, 0, &from.q)?;
    let mut input = ruckig_input(from, limits);
    input.control_interface = ControlInterface::Velocity;
    // The velocity interface does not honour position limits; the checker still verifies them.
    input.min_position = None;
    input.max_position = None;
    let trajectory = ruckig_calculate(&input, options.dt)?;
    let mut sampled = sample_ruckig(&trajectory, options.dt, None, options);
    if let Some(last) = sampled.samples.last_mut() {
        last.qd = [0.0; ARM_DOF];
        last.qdd = [0.0; ARM_DOF];
    }
    checked(sampled, limits, &options.check)
}
