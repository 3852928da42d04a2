//! toppra through the bridge: the request `knowdemo_bridge.timing.toppra` takes, its response, and the
//! time parameterisation of a geometric path ([`parameterize_toppra`]) with its slow-down retries.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::super::check::{check_trajectory, CheckOptions, CheckReport};
use super::super::limits::{JointLimits, JointVector};
use super::super::trajectory::{GripperCommand, JointTrajectory, SegmentKind, TrajectorySample};
use super::{check_dt, check_in_limits, TimingError};
use crate::robot::ARM_DOF;

/// The request `knowdemo_bridge.timing.toppra` takes (see python_bridge/knowdemo_bridge/timing.py).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToppraRequest {
    /// Joint waypoints of the path, rad.
    pub waypoints: Vec<JointVector>,
    /// Velocity limit per joint, rad/s.
    pub vel_limits: JointVector,
    /// Acceleration limit per joint, rad/s².
    pub acc_limits: JointVector,
    /// Sampling period, s.
    pub dt: f64,
    /// Number of evenly spaced TOPP-RA grid points; `None` lets toppra propose a grid (at least 100).
    pub gridpoints: Option<usize>,
    /// Uniform slow-down (>= 1) applied to toppra's result before sampling.
    pub time_scale: f64,
}

/// What the toppra call reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ToppraStatus {
    Ok,
    /// No parameterisation satisfies the limits (a result, not a fault).
    Infeasible,
}

/// The response of `knowdemo_bridge.timing.toppra`: samples at `t[i] = i * dt`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToppraResponse {
    pub status: ToppraStatus,
    #[serde(default)]
    pub message: String,
    pub t: Vec<f64>,
    pub q: Vec<Vec<f64>>,
    pub qd: Vec<Vec<f64>>,
    pub qdd: Vec<Vec<f64>>,
    /// Duration of the motion (before holding at the end), s.
    #[serde(default)]
    pub duration: f64,
    /// Grid points toppra used.
    #[serde(default)]
    pub gridpoints: usize,
    /// Seconds spent inside Python: `setup_s`, `solve_s`, `sample_s` (empty when not reported).
    #[serde(default)]
    pub timings: BTreeMap<String, f64>,
}

/// A fault of the solver backend (the bridge failed, not the problem): a short `reason` fit for counting
/// and a full `message`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SolverFailure {
    pub reason: String,
    pub message: String,
}

impl std::fmt::Display for SolverFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.message, self.reason)
    }
}

/// Something that runs toppra (the backend adapter's `TimingBackend`, or a test double).
pub trait ToppraSolver {
    /// Runs one toppra request.
    fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure>;
}

/// Options of [`parameterize_toppra`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ToppraOptions {
    /// Sampling period, s. Default 0.01.
    pub dt: f64,
    /// Evenly spaced TOPP-RA grid points; `None` = toppra's own proposal. Default `None`.
    pub gridpoints: Option<usize>,
    /// How many toppra calls (the first plus slow-downs) before giving up. Default 5.
    pub max_solver_calls: usize,
    /// Extra slow-down beyond the measured excess at each retry (0.002 = 0.2 %). Default 0.002.
    pub rescale_margin: f64,
    /// The fraction of the velocity and acceleration limits handed to toppra, in (0, 1]: toppra holds its
    /// limits only at grid points, so it is given slightly less than the checker checks. Default 0.98.
    pub limit_margin: f64,
    /// What the checker checks. Default: everything.
    pub check: CheckOptions,
    /// The gripper command of every sample. Default `Open`.
    pub gripper: GripperCommand,
    /// The segment label of every sample. Default none.
    pub segment: Option<SegmentKind>,
}

impl Default for ToppraOptions {
    fn default() -> Self {
        Self {
            dt: 0.01,
            gridpoints: None,
            max_solver_calls: 5,
            rescale_margin: 0.002,
            limit_margin: 0.98,
            check: CheckOptions::default(),
            gripper: GripperCommand::Open,
            segment: None,
        }
    }
}

/// A trajectory timed by toppra, with how it was obtained.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimedPath {
    pub trajectory: JointTrajectory,
    /// The uniform slow-down applied to toppra's result (1 = none).
    pub time_scale: f64,
    /// toppra calls made.
    pub solver_calls: usize,
    /// Seconds spent inside toppra's Python function over all calls (from the response's `timings`).
    pub solver_s: f64,
    /// The checker's (passing) report.
    pub report: CheckReport,
}

fn row(name: &str, i: usize, values: Option<&Vec<f64>>) -> Result<JointVector, TimingError> {
    let Some(values) = values else {
        return Err(TimingError::MalformedResponse {
            message: format!("{name}[{i}] is missing"),
        });
    };
    values
        .as_slice()
        .try_into()
        .map_err(|_| TimingError::MalformedResponse {
            message: format!(
                "{name}[{i}] has {} values, expected {ARM_DOF}",
                values.len()
            ),
        })
}

/// Converts a toppra response to a trajectory whose samples all carry `gripper` and `segment`.
///
/// Errors: [`TimingError::Infeasible`] for status infeasible, [`TimingError::MalformedResponse`] when the
/// arrays do not have one 7-vector per time.
pub fn trajectory_from_response(
    response: &ToppraResponse,
    gripper: GripperCommand,
    segment: Option<SegmentKind>,
) -> Result<JointTrajectory, TimingError> {
    if response.status == ToppraStatus::Infeasible {
        return Err(TimingError::Infeasible {
            message: response.message.clone(),
        });
    }
    let n = response.t.len();
    if response.q.len() != n || response.qd.len() != n || response.qdd.len() != n {
        return Err(TimingError::MalformedResponse {
            message: format!(
                "{n} times but {} q, {} qd, {} qdd rows",
                response.q.len(),
                response.qd.len(),
                response.qdd.len()
            ),
        });
    }
    let samples = response
        .t
        .iter()
        .enumerate()
        .map(|(i, &time_s)| {
            Ok(TrajectorySample {
                time_s,
                q: row("q", i, response.q.get(i))?,
                qd: row("qd", i, response.qd.get(i))?,
                qdd: row("qdd", i, response.qdd.get(i))?,
                gripper,
                segment,
            })
        })
        .collect::<Result<Vec<_>, TimingError>>()?;
    Ok(JointTrajectory::new(samples))
}

/// How far (rad) the backend's last sample may be from the last waypoint: JSON number parsing may lose an
/// ulp on the way through Python.
const END_TOLERANCE_RAD: f64 = 1e-9;

/// Puts the last sample exactly on the last waypoint (the bridge does, but JSON parsing can lose an ulp).
///
/// Errors: [`TimingError::MalformedResponse`] when it is further than [`END_TOLERANCE_RAD`] away.
fn end_exactly_at(
    trajectory: &mut JointTrajectory,
    waypoints: &[JointVector],
) -> Result<(), TimingError> {
    let (Some(last), Some(goal)) = (trajectory.samples.last_mut(), waypoints.last()) else {
        return Err(TimingError::MalformedResponse {
            message: "no samples".into(),
        });
    };
    let off = last
        .q
        .iter()
        .zip(goal)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    if off.is_nan() || off > END_TOLERANCE_RAD {
        return Err(TimingError::MalformedResponse {
            message: format!("the last sample is {off} rad from the last waypoint"),
        });
    }
    last.q = *goal;
    Ok(())
}

/// The uniform slow-down factor that brings the worst violation of `report` back within its limit:
/// velocity scales as 1/k, acceleration (and the position/velocity residual) as 1/k², jerk (and the
/// velocity/acceleration residual) as 1/k³.
fn required_slowdown(report: &CheckReport) -> f64 {
    use super::super::check::Quantity;
    let root = |q: Quantity, p: f64| report.worst_ratio(q).map_or(1.0, |r| r.powf(1.0 / p));
    [
        root(Quantity::Velocity, 1.0),
        root(Quantity::Acceleration, 2.0),
        root(Quantity::PositionVelocityConsistency, 2.0),
        root(Quantity::Jerk, 3.0),
        root(Quantity::VelocityAccelerationConsistency, 3.0),
    ]
    .into_iter()
    .fold(1.0, f64::max)
}

/// Times a geometric joint path with toppra, rest to rest, under `limits`' velocity and acceleration
/// limits (scale them first with [`JointLimits::scaled`]), sampled every `options.dt`, and checks the
/// result against all of `limits` (jerk too, unless `options.check.jerk` is off). While the checker finds
/// only speed violations (velocity, acceleration, jerk, consistency), toppra's result is slowed down
/// uniformly by the factor that cures the worst of them (plus `rescale_margin`) and checked again.
///
/// The last sample is exactly the last waypoint, at rest; sample times are `i * dt`.
///
/// Errors: [`TimingError::NoWaypoints`], [`TimingError::WaypointOutOfLimits`] (the first bad waypoint),
/// [`TimingError::InvalidOption`], [`TimingError::Limits`], [`TimingError::Infeasible`],
/// [`TimingError::Solver`], [`TimingError::MalformedResponse`], and [`TimingError::CheckFailed`] when
/// violations remain that slowing down cannot cure (a spline overshooting a position limit) or that
/// `max_solver_calls` did not cure.
pub fn parameterize_toppra(
    solver: &impl ToppraSolver,
    waypoints: &[JointVector],
    limits: &JointLimits,
    options: &ToppraOptions,
) -> Result<TimedPath, TimingError> {
    limits.validate()?;
    check_dt(options.dt)?;
    if options.gridpoints == Some(1) || options.gridpoints == Some(0) {
        return Err(TimingError::InvalidOption {
            field: "gridpoints",
            value: options.gridpoints.map_or(0.0, |g| g as f64),
            reason: "needs at least 2 grid points (or None for toppra's choice)",
        });
    }
    if !(options.rescale_margin.is_finite() && options.rescale_margin >= 0.0) {
        return Err(TimingError::InvalidOption {
            field: "rescale_margin",
            value: options.rescale_margin,
            reason: "must be finite and non-negative",
        });
    }
    if !(options.limit_margin > 0.0 && options.limit_margin <= 1.0) {
        return Err(TimingError::InvalidOption {
            field: "limit_margin",
            value: options.limit_margin,
            reason: "must lie in (0, 1]",
        });
    }
    if waypoints.is_empty() {
        return Err(TimingError::NoWaypoints);
    }
    for (index, q) in waypoints.iter().enumerate() {
        check_in_limits(limits, index, q)?;
    }
    let margin = options.limit_margin;
    let mut request = ToppraRequest {
        waypoints: waypoints.to_vec(),
        vel_limits: limits.velocity.map(|v| v * margin),
        acc_limits: limits.acceleration.map(|a| a * margin),
        dt: options.dt,
        gridpoints: options.gridpoints,
        time_scale: 1.0,
    };
    let mut calls = 0;
    let mut solver_s = 0.0;
    loop {
        let response = solver.toppra(&request).map_err(TimingError::Solver)?;
        calls += 1;
        solver_s += response.timings.values().sum::<f64>();
        let mut trajectory = trajectory_from_response(&response, options.gripper, options.segment)?;
        end_exactly_at(&mut trajectory, waypoints)?;
        let report = check_trajectory(&trajectory, limits, &options.check);
        if report.is_ok() {
            return Ok(TimedPath {
                trajectory,
                time_scale: request.time_scale,
                solver_calls: calls,
                solver_s,
                report,
            });
        }
        if !report.only_speed_violations() || calls >= options.max_solver_calls.max(1) {
            return Err(TimingError::CheckFailed {
                report: Box::new(report),
                time_scale: request.time_scale,
            });
        }
        request.time_scale *= required_slowdown(&report) * (1.0 + options.rescale_margin);
    }
}
