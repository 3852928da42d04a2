//! Time parameterisation of joint paths for the Panda: toppra (through a [`ToppraSolver`] backend) for
//! geometric paths, ruckig (the pure-Rust `rsruckig`) for jerk-limited state-to-state segments. Every result
//! goes through the independent checker ([`check_trajectory`]) before it is returned.
//!
//! # Which one when
//! - **toppra** ([`parameterize_toppra`]): a multi-waypoint geometric path that must be followed as given,
//!   such as interaction segments (approach, grasp, lift, articulate, push) from sequential IK. toppra is
//!   time-optimal along the path under velocity and acceleration limits; it knows no jerk limit, and its
//!   constant-acceleration parametrisation has acceleration steps. The path between waypoints is a cubic
//!   spline through them (parameterised by cumulative joint distance), so it can differ slightly from
//!   straight joint-space lines between waypoints. toppra enforces its limits only at its grid points and
//!   can exceed them by about 0.5 % in between (STACK.md); the result is therefore checked, and while only
//!   speed limits are exceeded the whole motion is slowed down uniformly (`time_scale`) and checked again.
//!   Jerk: each acceleration step of toppra's result is at most `2 a_max`; the checker's finite-difference
//!   jerk is that step over `dt`, so with the Panda's jerk limits (500 `a_max`) toppra's result passes the
//!   jerk check at `dt >= 0.004 s` (10 ms by default) but not at 1 kHz: there, turn `check.jerk` off and
//!   leave jerk to the controller, or use ruckig.
//! - **ruckig** ([`ruckig_segment`], [`ruckig_rest_to_rest`], [`ruckig_stop`]): rest-to-rest free-space
//!   transitions between interactions, and wherever jerk limits matter: joining or stopping from a moving
//!   state (smoothing the stops between segments). Ruckig is time-optimal and synchronised over all 7
//!   joints under velocity, acceleration and jerk limits (and keeps within position limits), but it moves
//!   every joint on its own profile, so the joint-space path between the two states is not prescribed.
//! - **joining** ([`join_segments`]): parts timed either way are concatenated; where one part does not
//!   start in the state the previous one ends in, a ruckig transit is inserted, and the whole is checked.
//!
//! Units: seconds, radians, rad/s, rad/s², rad/s³.

use std::collections::BTreeMap;

use rsruckig::prelude::{
    ControlInterface, DurationDiscretization, InputParameter, Ruckig, RuckigResult,
    ThrowErrorHandler, Trajectory,
};
use serde::{Deserialize, Serialize};

use super::check::{check_trajectory, CheckOptions, CheckReport};
use super::limits::{JointLimits, JointVector, LimitsError, OutOfRange, ARM_DOF};
use super::trajectory::{GripperCommand, JointTrajectory, SegmentKind, TrajectorySample};

/// A joint-space state: positions (rad), velocities (rad/s), accelerations (rad/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    pub q: JointVector,
    pub qd: JointVector,
    pub qdd: JointVector,
}

impl JointState {
    /// At rest at `q`.
    pub fn at_rest(q: JointVector) -> Self {
        Self {
            q,
            qd: [0.0; ARM_DOF],
            qdd: [0.0; ARM_DOF],
        }
    }
}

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

/// Errors of time parameterisation.
#[derive(Debug, Clone, thiserror::Error)]
pub enum TimingError {
    /// A path needs at least one waypoint.
    #[error("the path has no waypoints")]
    NoWaypoints,
    /// A waypoint (or a segment's start or target state) is outside the position limits or not finite.
    #[error("waypoint {index} is out of limits: {}", .joints.iter().map(|j| j.to_string()).collect::<Vec<_>>().join("; "))]
    WaypointOutOfLimits {
        index: usize,
        joints: Vec<OutOfRange>,
    },
    /// An option has an unusable value.
    #[error("option {field} = {value} is invalid: {reason}")]
    InvalidOption {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// The limits are invalid.
    #[error(transparent)]
    Limits(#[from] LimitsError),
    /// toppra found no parameterisation within the limits.
    #[error("toppra: infeasible: {message}")]
    Infeasible { message: String },
    /// The backend failed.
    #[error("toppra backend: {0}")]
    Solver(SolverFailure),
    /// The backend's answer is not a trajectory of 7-joint samples.
    #[error("toppra backend returned a malformed response: {message}")]
    MalformedResponse { message: String },
    /// The timed trajectory failed the checker (after `time_scale` slow-down for toppra).
    #[error("timed trajectory fails the checker at time_scale {time_scale}: {report}")]
    CheckFailed {
        report: Box<CheckReport>,
        time_scale: f64,
    },
    /// Ruckig rejected the input or found no trajectory.
    #[error("ruckig: {message}")]
    Ruckig { message: String },
}

impl TimingError {
    /// A short reason, fit for counting failures by kind.
    pub fn reason(&self) -> &'static str {
        match self {
            TimingError::NoWaypoints => "timing:no_waypoints",
            TimingError::WaypointOutOfLimits { .. } => "timing:waypoint_out_of_limits",
            TimingError::InvalidOption { .. } => "timing:invalid_option",
            TimingError::Limits(_) => "timing:invalid_limits",
            TimingError::Infeasible { .. } => "timing:infeasible",
            TimingError::Solver(_) => "timing:backend",
            TimingError::MalformedResponse { .. } => "timing:malformed_response",
            TimingError::CheckFailed { .. } => "timing:check_failed",
            TimingError::Ruckig { .. } => "timing:ruckig",
        }
    }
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

fn check_dt(dt: f64) -> Result<(), TimingError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(TimingError::InvalidOption {
            field: "dt",
            value: dt,
            reason: "must be finite and positive",
        })
    }
}

fn check_in_limits(limits: &JointLimits, index: usize, q: &JointVector) -> Result<(), TimingError> {
    let joints = limits.out_of_range(q, 0.0);
    if joints.is_empty() {
        Ok(())
    } else {
        Err(TimingError::WaypointOutOfLimits { index, joints })
    }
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
    use super::check::Quantity;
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

fn checked(
    trajectory: JointTrajectory,
    limits: &JointLimits,
    options: &CheckOptions,
) -> Result<JointTrajectory, TimingError> {
    let report = check_trajectory(&trajectory, limits, options);
    if report.is_ok() {
        Ok(trajectory)
    } else {
        Err(TimingError::CheckFailed {
            report: Box::new(report),
            time_scale: 1.0,
        })
    }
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
/// achieved: it falls back to time synchronisation, off the edge by up to 0.02 rad on Cup-to-Cabinet
/// transfers, where a timed motion then touched a bottle beside its checked edge.)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::check::Quantity;
    use crate::plan::limits::LimitScaling;
    use std::cell::RefCell;

    const HOME: JointVector = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    const READY: JointVector = [1.2, 0.3, -0.5, -1.2, 0.4, 2.2, -0.3];

    fn panda() -> JointLimits {
        JointLimits::panda()
    }

    #[test]
    fn rest_to_rest_passes_the_checker_under_jerk_limits() {
        let limits = panda();
        let traj = ruckig_rest_to_rest(&HOME, &READY, &limits, &RuckigOptions::default()).unwrap();
        let report = check_trajectory(&traj, &limits, &CheckOptions::default());
        assert!(report.is_ok(), "{report}");
        let first = traj.first().unwrap();
        let last = traj.last().unwrap();
        assert_eq!(first.q, HOME);
        assert_eq!(last.q, READY);
        assert_eq!(last.qd, [0.0; ARM_DOF]);
        // Uniform sampling at 10 ms, duration a whole number of periods.
        for (i, s) in traj.samples.iter().enumerate() {
            assert!((s.time_s - i as f64 * 0.01).abs() < 1e-12);
        }
        // Time-optimal: some limit is (nearly) reached.
        let u = report.utilisation;
        assert!(
            u.velocity > 0.9 || u.acceleration > 0.9 || u.jerk > 0.9,
            "{u:?}"
        );
        // The sample before the end is already close to the target (ruckig lands on it, not a jump).
        let before = &traj.samples[traj.len() - 2];
        for (a, b) in before.q.iter().zip(&READY) {
            assert!((a - b).abs() < 1e-3);
        }
    }

    #[test]
    fn random_segments_pass_the_checker_under_jerk_limits() {
        use rand::{Rng, SeedableRng};
        let limits = panda();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let random_q = |rng: &mut rand_chacha::ChaCha8Rng| {
            let mut q = [0.0; ARM_DOF];
            for (j, v) in q.iter_mut().enumerate() {
                *v = rng.random_range(limits.position_min[j]..=limits.position_max[j]);
            }
            q
        };
        for k in 0..200 {
            let a = random_q(&mut rng);
            let b = random_q(&mut rng);
            let scaling = LimitScaling::uniform(rng.random_range(0.1..=1.0));
            let scaled = limits.scaled(scaling).unwrap();
            let dt = if k % 2 == 0 { 0.01 } else { 0.001 };
            let options = RuckigOptions {
                dt,
                ..RuckigOptions::default()
            };
            let traj = ruckig_rest_to_rest(&a, &b, &scaled, &options)
                .unwrap_or_else(|e| panic!("segment {k}: {e}"));
            assert_eq!(traj.last().unwrap().q, b);
            let report = check_trajectory(&traj, &scaled, &CheckOptions::default());
            assert!(report.is_ok(), "segment {k}: {report}");
            // Exactly on the straight edge: every sample is a + s (b - a) with one s for all joints.
            let (j, _) = (0..ARM_DOF)
                .map(|j| (j, (b[j] - a[j]).abs()))
                .fold((0, 0.0), |m, x| if x.1 > m.1 { x } else { m });
            for smp in &traj.samples {
                let s = (smp.q[j] - a[j]) / (b[j] - a[j]);
                assert!((-1e-12..=1.0 + 1e-12).contains(&s), "segment {k}: s = {s}");
                for i in 0..ARM_DOF {
                    let off = (a[i] + s * (b[i] - a[i]) - smp.q[i]).abs();
                    assert!(
                        off < 1e-9,
                        "segment {k}: joint {i} is {off} rad off the edge"
                    );
                }
            }
        }
    }

    #[test]
    fn join_inserts_a_transit_only_where_parts_do_not_meet() {
        let limits = panda();
        const OTHER: JointVector = [-0.8, 0.6, 0.9, -2.0, -0.5, 1.0, 1.5];
        let with = |segment, gripper| RuckigOptions {
            segment: Some(segment),
            gripper,
            ..RuckigOptions::default()
        };
        let push = ruckig_rest_to_rest(
            &HOME,
            &READY,
            &limits,
            &with(SegmentKind::Push, GripperCommand::Close),
        )
        .unwrap();
        let lift = ruckig_rest_to_rest(
            &OTHER,
            &HOME,
            &limits,
            &with(SegmentKind::Lift, GripperCommand::Open),
        )
        .unwrap();
        let back = ruckig_rest_to_rest(
            &HOME,
            &READY,
            &limits,
            &with(SegmentKind::Withdraw, GripperCommand::Open),
        )
        .unwrap();
        let joined = join_segments(
            &[push.clone(), lift.clone(), back.clone()],
            &limits,
            &RuckigOptions::default(),
        )
        .unwrap();
        let report = check_trajectory(&joined, &limits, &CheckOptions::default());
        assert!(report.is_ok(), "{report}");
        let transit: Vec<_> = joined
            .samples
            .iter()
            .filter(|s| s.segment == Some(SegmentKind::Transit))
            .collect();
        assert!(!transit.is_empty());
        // The transit carries the gripper command of the part before it, and links READY to OTHER.
        assert!(transit.iter().all(|s| s.gripper == GripperCommand::Close));
        assert_eq!(transit.last().unwrap().q, OTHER);
        // Order of labels: push, transit, lift, withdraw; no transit between lift and withdraw.
        let mut order: Vec<SegmentKind> = vec![];
        for s in &joined.samples {
            let k = s.segment.unwrap();
            if order.last() != Some(&k) {
                order.push(k);
            }
        }
        assert_eq!(
            order,
            [
                SegmentKind::Push,
                SegmentKind::Transit,
                SegmentKind::Lift,
                SegmentKind::Withdraw
            ]
        );
        let transit_s = (transit.len()) as f64 * 0.01;
        let expected = push.duration_s() + lift.duration_s() + back.duration_s() + transit_s;
        assert!((joined.duration_s() - expected).abs() < 1e-9);
        assert_eq!(joined.last().unwrap().q, READY);
        assert!(matches!(
            join_segments(&[], &limits, &RuckigOptions::default()),
            Err(TimingError::NoWaypoints)
        ));
    }

    #[test]
    fn scaled_limits_are_respected_and_slower() {
        let full = panda();
        let half = full.scaled(LimitScaling::uniform(0.5)).unwrap();
        let fast = ruckig_rest_to_rest(&HOME, &READY, &full, &RuckigOptions::default()).unwrap();
        let slow = ruckig_rest_to_rest(&HOME, &READY, &half, &RuckigOptions::default()).unwrap();
        assert!(slow.duration_s() > fast.duration_s() * 1.3);
        let report = check_trajectory(&slow, &half, &CheckOptions::default());
        assert!(report.is_ok(), "{report}");
        // The fast one breaks the halved limits.
        let strict = check_trajectory(&fast, &half, &CheckOptions::default());
        assert!(
            strict.worst_ratio(Quantity::Velocity).is_some()
                || strict.worst_ratio(Quantity::Acceleration).is_some()
        );
    }

    #[test]
    fn state_to_state_segment_and_stop_pass_the_checker() {
        let limits = panda();
        let mut moving = JointState::at_rest(READY);
        moving.qd = [0.5, -0.3, 0.2, 0.1, 0.0, -0.4, 0.6];
        moving.qdd = [1.0, 0.0, -1.0, 0.5, 0.0, 0.0, 2.0];
        let options = RuckigOptions {
            segment: Some(SegmentKind::Transit),
            ..RuckigOptions::default()
        };
        let seg = ruckig_segment(&JointState::at_rest(HOME), &moving, &limits, &options).unwrap();
        assert_eq!(seg.last().unwrap().qd, moving.qd);
        assert!(seg
            .samples
            .iter()
            .all(|s| s.segment == Some(SegmentKind::Transit)));
        let stop = ruckig_stop(&moving, &limits, &options).unwrap();
        assert!(stop.len() > 2);
        assert_eq!(stop.last().unwrap().qd, [0.0; ARM_DOF]);
        let mut joined = seg.clone();
        joined.append(&stop);
        let report = check_trajectory(&joined, &limits, &CheckOptions::default());
        assert!(report.is_ok(), "{report}");
    }

    #[test]
    fn segment_rejects_targets_out_of_limits() {
        let mut bad = READY;
        bad[3] = 0.2;
        let err =
            ruckig_rest_to_rest(&HOME, &bad, &panda(), &RuckigOptions::default()).unwrap_err();
        let TimingError::WaypointOutOfLimits { index, joints } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(*index, 1);
        assert_eq!(joints[0].joint, "panda_joint4");
        let err = ruckig_rest_to_rest(
            &HOME,
            &READY,
            &panda(),
            &RuckigOptions {
                dt: 0.0,
                ..RuckigOptions::default()
            },
        )
        .unwrap_err();
        assert_eq!(err.reason(), "timing:invalid_option");
    }

    #[test]
    fn ruckig_reports_unreachable_states() {
        let mut too_fast = JointState::at_rest(READY);
        too_fast.qd[0] = 5.0; // beyond the 2.175 rad/s limit
        let err = ruckig_segment(
            &JointState::at_rest(HOME),
            &too_fast,
            &panda(),
            &RuckigOptions::default(),
        )
        .unwrap_err();
        assert!(matches!(err, TimingError::Ruckig { .. }), "{err:?}");
    }

    /// A toppra stand-in: a straight-line, rest-to-rest cosine-velocity move from the first to the last
    /// waypoint lasting `duration * time_scale` (slowed down like the bridge does).
    struct FakeToppra {
        /// Duration at time_scale 1, s.
        duration: f64,
        calls: RefCell<Vec<f64>>,
        status: ToppraStatus,
    }

    impl ToppraSolver for FakeToppra {
        fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure> {
            self.calls.borrow_mut().push(request.time_scale);
            let (Some(a), Some(b)) = (request.waypoints.first(), request.waypoints.last()) else {
                return Err(SolverFailure {
                    reason: "test".into(),
                    message: "no waypoints".into(),
                });
            };
            let big_t = self.duration * request.time_scale;
            let n = (big_t / request.dt).ceil() as usize;
            let mut resp = ToppraResponse {
                status: self.status,
                message: String::new(),
                t: vec![],
                q: vec![],
                qd: vec![],
                qdd: vec![],
                duration: big_t,
                gridpoints: 0,
                timings: BTreeMap::new(),
            };
            if self.status == ToppraStatus::Infeasible {
                resp.message = "fake infeasible".into();
                return Ok(resp);
            }
            let w = std::f64::consts::PI / big_t;
            for i in 0..=n {
                let t = (i as f64 * request.dt).min(big_t);
                // s(t) = (1 - cos(w t)) / 2
                let s = (1.0 - (w * t).cos()) / 2.0;
                let sd = w * (w * t).sin() / 2.0;
                let sdd = w * w * (w * t).cos() / 2.0;
                resp.t.push(i as f64 * request.dt);
                resp.q
                    .push((0..ARM_DOF).map(|j| a[j] + (b[j] - a[j]) * s).collect());
                resp.qd
                    .push((0..ARM_DOF).map(|j| (b[j] - a[j]) * sd).collect());
                resp.qdd
                    .push((0..ARM_DOF).map(|j| (b[j] - a[j]) * sdd).collect());
            }
            Ok(resp)
        }
    }

    #[test]
    fn toppra_result_over_the_limits_is_slowed_down_until_it_passes() {
        // joint 2 moves 1.05 rad: peak velocity 1.05 * pi / (2 T); with T = 0.75 s that is 2.2 rad/s,
        // 1 % over panda_joint2's 2.175 rad/s, and the acceleration 1.05 * pi² / (2 T²) = 9.2 over 7.5.
        let mut to = HOME;
        to[1] += 1.05;
        let fake = FakeToppra {
            duration: 0.75,
            calls: RefCell::new(vec![]),
            status: ToppraStatus::Ok,
        };
        let options = ToppraOptions {
            check: CheckOptions {
                jerk: false,
                ..CheckOptions::default()
            },
            ..ToppraOptions::default()
        };
        let timed = parameterize_toppra(&fake, &[HOME, to], &panda(), &options).unwrap();
        assert!(timed.report.is_ok());
        assert!(timed.solver_calls >= 2);
        let calls = fake.calls.borrow();
        assert_eq!(calls[0], 1.0);
        // acceleration needs sqrt(9.21 / 7.5) = 1.108
        assert!(
            timed.time_scale > 1.10 && timed.time_scale < 1.13,
            "{}",
            timed.time_scale
        );
        assert_eq!(timed.trajectory.last().unwrap().q, to);
    }

    #[test]
    fn toppra_infeasible_and_bad_input_are_errors_with_reasons() {
        let fake = FakeToppra {
            duration: 1.0,
            calls: RefCell::new(vec![]),
            status: ToppraStatus::Infeasible,
        };
        let err = parameterize_toppra(&fake, &[HOME, READY], &panda(), &ToppraOptions::default())
            .unwrap_err();
        assert_eq!(err.reason(), "timing:infeasible");
        let err = parameterize_toppra(&fake, &[], &panda(), &ToppraOptions::default()).unwrap_err();
        assert!(matches!(err, TimingError::NoWaypoints));
        let mut bad = READY;
        bad[5] = -1.0;
        let err = parameterize_toppra(
            &fake,
            &[HOME, READY, bad],
            &panda(),
            &ToppraOptions::default(),
        )
        .unwrap_err();
        assert!(
            matches!(err, TimingError::WaypointOutOfLimits { index: 2, .. }),
            "{err:?}"
        );
        assert!(err.to_string().contains("panda_joint6 = -1 rad"), "{err}");
        // Only the valid call reached the solver.
        assert_eq!(fake.calls.borrow().len(), 1);
    }

    #[test]
    fn toppra_gives_up_after_max_solver_calls() {
        let mut to = HOME;
        to[1] += 1.05;
        let fake = FakeToppra {
            duration: 0.3,
            calls: RefCell::new(vec![]),
            status: ToppraStatus::Ok,
        };
        let options = ToppraOptions {
            max_solver_calls: 1,
            ..ToppraOptions::default()
        };
        let err = parameterize_toppra(&fake, &[HOME, to], &panda(), &options).unwrap_err();
        let TimingError::CheckFailed { report, time_scale } = &err else {
            panic!("{err:?}");
        };
        assert_eq!(*time_scale, 1.0);
        assert!(report.worst_ratio(Quantity::Velocity).unwrap() > 2.0);
    }

    #[test]
    fn malformed_response_is_reported() {
        let resp = ToppraResponse {
            status: ToppraStatus::Ok,
            message: String::new(),
            t: vec![0.0, 0.01],
            q: vec![HOME.to_vec(), vec![0.0; 6]],
            qd: vec![vec![0.0; 7]; 2],
            qdd: vec![vec![0.0; 7]; 2],
            duration: 0.01,
            gridpoints: 2,
            timings: BTreeMap::new(),
        };
        let err = trajectory_from_response(&resp, GripperCommand::Open, None).unwrap_err();
        assert!(err.to_string().contains("q[1] has 6 values"), "{err}");
    }

    struct RecordingToppra(RefCell<Vec<ToppraRequest>>);

    impl ToppraSolver for RecordingToppra {
        fn toppra(&self, request: &ToppraRequest) -> Result<ToppraResponse, SolverFailure> {
            self.0.borrow_mut().push(request.clone());
            Ok(ToppraResponse {
                status: ToppraStatus::Infeasible,
                message: "recorded".into(),
                t: vec![],
                q: vec![],
                qd: vec![],
                qdd: vec![],
                duration: 0.0,
                gridpoints: 0,
                timings: BTreeMap::new(),
            })
        }
    }

    #[test]
    fn toppra_is_given_margined_limits_and_bad_margins_are_rejected() {
        let limits = panda();
        let solver = RecordingToppra(RefCell::new(vec![]));
        let options = ToppraOptions::default();
        let err = parameterize_toppra(&solver, &[HOME, READY], &limits, &options).unwrap_err();
        assert!(matches!(err, TimingError::Infeasible { .. }), "{err}");
        let sent = solver.0.borrow();
        for j in 0..ARM_DOF {
            assert!((sent[0].vel_limits[j] - 0.98 * limits.velocity[j]).abs() < 1e-12);
            assert!((sent[0].acc_limits[j] - 0.98 * limits.acceleration[j]).abs() < 1e-12);
        }
        for bad in [0.0, 1.5, f64::NAN] {
            let options = ToppraOptions {
                limit_margin: bad,
                ..ToppraOptions::default()
            };
            let err = parameterize_toppra(&solver, &[HOME, READY], &limits, &options).unwrap_err();
            assert!(
                matches!(
                    err,
                    TimingError::InvalidOption {
                        field: "limit_margin",
                        ..
                    }
                ),
                "{err}"
            );
        }
    }
}
