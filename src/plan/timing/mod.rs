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
//!
//! The files: [`toppra`] (the bridge's toppra request and response, [`parameterize_toppra`]), [`ruckig`]
//! (jerk-limited segments), [`join`] ([`join_segments`]); here the joint state and the errors.

pub mod join;
pub mod ruckig;
pub mod toppra;

#[cfg(test)]
mod tests;

use serde::{Deserialize, Serialize};

use super::check::{check_trajectory, CheckOptions, CheckReport};
use super::limits::{JointLimits, JointVector, LimitsError, OutOfRange};
use super::trajectory::JointTrajectory;
use crate::robot::ARM_DOF;

pub use join::{join_segments, JOIN_TOLERANCE};
pub use ruckig::{ruckig_rest_to_rest, ruckig_segment, ruckig_stop, RuckigOptions};
pub use toppra::{
    parameterize_toppra, trajectory_from_response, SolverFailure, TimedPath, ToppraOptions,
    ToppraRequest, ToppraResponse, ToppraSolver, ToppraStatus,
};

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

/// The kind of a [`TimingError`], without its data: what failure counts are keyed by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TimingFailure {
    NoWaypoints,
    WaypointOutOfLimits,
    InvalidOption,
    InvalidLimits,
    Infeasible,
    Backend,
    MalformedResponse,
    CheckFailed,
    Ruckig,
}

impl TimingFailure {
    /// The snake_case name (`infeasible`, `check_failed`, ...).
    pub fn as_str(&self) -> &'static str {
        match self {
            TimingFailure::NoWaypoints => "no_waypoints",
            TimingFailure::WaypointOutOfLimits => "waypoint_out_of_limits",
            TimingFailure::InvalidOption => "invalid_option",
            TimingFailure::InvalidLimits => "invalid_limits",
            TimingFailure::Infeasible => "infeasible",
            TimingFailure::Backend => "backend",
            TimingFailure::MalformedResponse => "malformed_response",
            TimingFailure::CheckFailed => "check_failed",
            TimingFailure::Ruckig => "ruckig",
        }
    }
}

impl TimingError {
    /// The error's kind.
    pub fn kind(&self) -> TimingFailure {
        match self {
            TimingError::NoWaypoints => TimingFailure::NoWaypoints,
            TimingError::WaypointOutOfLimits { .. } => TimingFailure::WaypointOutOfLimits,
            TimingError::InvalidOption { .. } => TimingFailure::InvalidOption,
            TimingError::Limits(_) => TimingFailure::InvalidLimits,
            TimingError::Infeasible { .. } => TimingFailure::Infeasible,
            TimingError::Solver(_) => TimingFailure::Backend,
            TimingError::MalformedResponse { .. } => TimingFailure::MalformedResponse,
            TimingError::CheckFailed { .. } => TimingFailure::CheckFailed,
            TimingError::Ruckig { .. } => TimingFailure::Ruckig,
        }
    }

    /// A short reason, fit for counting failures by kind: `timing:` and the kind's name.
    pub fn reason(&self) -> String {
        format!("timing:{}", self.kind().as_str())
    }
}

/// `dt` (s) must be finite and positive.
pub(super) fn check_dt(dt: f64) -> Result<(), TimingError> {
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

/// Waypoint `index` (`q`) must be within the position limits.
pub(super) fn check_in_limits(
    limits: &JointLimits,
    index: usize,
    q: &JointVector,
) -> Result<(), TimingError> {
    let joints = limits.out_of_range(q, 0.0);
    if joints.is_empty() {
        Ok(())
    } else {
        Err(TimingError::WaypointOutOfLimits { index, joints })
    }
}

/// `trajectory` when it passes the checker, else [`TimingError::CheckFailed`].
pub(super) fn checked(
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
