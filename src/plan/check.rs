//! An independent checker for timed joint trajectories: every sample against position, velocity,
//! acceleration and jerk limits, monotonic time, finite values, gripper range, and the consistency of the
//! sampled positions, velocities and accelerations with one another. It shares no code with the time
//! parameterisers it checks; tests, the time parameterisers and export all run it.
//!
//! Tolerances (all documented on [`CheckOptions`]):
//! - velocity, acceleration and jerk may exceed their limit by `relative_tolerance` (default 1e-6) of it;
//!   positions may leave their range by `position_tolerance_rad` (default 1e-9 rad).
//! - jerk is the finite difference of sampled accelerations, `(qdd[i] - qdd[i-1]) / (t[i] - t[i-1])`, reported
//!   at sample `i`. By the mean value theorem a trajectory whose jerk really is bounded by `J` gives
//!   `|Δqdd / Δt| <= J` exactly, so only rounding needs a tolerance. A trajectory with acceleration steps
//!   (toppra's constant-acceleration segments) passes only while every step is at most `J · Δt`.
//! - position/velocity consistency: the trapezoid rule's error for a velocity that is Lipschitz with constant
//!   `A` (the acceleration limit) is at most `A · Δt² / 4`, so
//!   `|q[i] - q[i-1] - Δt (qd[i-1] + qd[i]) / 2| <= A (1 + relative_tolerance) Δt² / 4 + 1e-9 rad` must hold
//!   for any trajectory within its acceleration limit. A position jump or a velocity that does not match the
//!   motion fails this.
//! - velocity/acceleration consistency (with the jerk check): likewise
//!   `|qd[i] - qd[i-1] - Δt (qdd[i-1] + qdd[i]) / 2| <= J (1 + relative_tolerance) Δt² / 4 + 1e-9 rad/s`.

use std::collections::BTreeMap;

use serde::Serialize;

use super::limits::JointLimits;
use super::trajectory::{GripperCommand, JointTrajectory, TrajectorySample};
use crate::robot::{ARM_DOF, JOINT_NAMES};

/// Absolute slack of the consistency checks, in rad (positions) or rad/s (velocities): covers rounding.
pub const CONSISTENCY_ABS_TOLERANCE: f64 = 1e-9;

/// What a violation is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// The trajectory has no samples (value 0, limit 1).
    SampleCount,
    /// Time does not increase strictly (value: the time step, s; limit 0), or is not finite.
    Time,
    /// A joint value is NaN or infinite (value: that value).
    Finite,
    /// Joint position outside its range (limit: the bound it crosses), rad.
    Position,
    /// |qd| above the limit, rad/s.
    Velocity,
    /// |qdd| above the limit, rad/s².
    Acceleration,
    /// |finite-difference jerk| above the limit, rad/s³.
    Jerk,
    /// |trapezoid residual of q against qd| above its bound, rad.
    PositionVelocityConsistency,
    /// |trapezoid residual of qd against qdd| above its bound, rad/s.
    VelocityAccelerationConsistency,
    /// Commanded gripper width outside the gripper's range, m.
    GripperWidth,
}

impl Quantity {
    /// The snake_case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Quantity::SampleCount => "sample_count",
            Quantity::Time => "time",
            Quantity::Finite => "finite",
            Quantity::Position => "position",
            Quantity::Velocity => "velocity",
            Quantity::Acceleration => "acceleration",
            Quantity::Jerk => "jerk",
            Quantity::PositionVelocityConsistency => "position_velocity_consistency",
            Quantity::VelocityAccelerationConsistency => "velocity_acceleration_consistency",
            Quantity::GripperWidth => "gripper_width",
        }
    }
}

/// One failed check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// Index of the sample (for differences: the later of the two samples).
    pub sample: usize,
    /// That sample's time, s.
    pub time_s: f64,
    /// Joint index (0 = `panda_joint1`); `None` for time, sample-count and gripper violations.
    pub joint: Option<usize>,
    pub quantity: Quantity,
    /// The offending value (signed, for limits on magnitudes).
    pub value: f64,
    /// The limit or bound it was held to.
    pub limit: f64,
}

impl Violation {
    /// `|value| / |limit|`: how far over the limit (meaningful for velocity, acceleration and jerk).
    pub fn ratio(&self) -> f64 {
        self.value.abs() / self.limit.abs()
    }

    /// The URDF name of the joint, if the violation is about one.
    pub fn joint_name(&self) -> Option<&'static str> {
        self.joint.and_then(|j| JOINT_NAMES.get(j).copied())
    }
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "sample {} (t = {} s)", self.sample, self.time_s)?;
        if let Some(name) = self.joint_name() {
            write!(f, " {name}")?;
        }
        write!(
            f,
            ": {} {} violates limit {}",
            self.quantity.as_str(),
            self.value,
            self.limit
        )
    }
}

/// What to check and with which tolerances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CheckOptions {
    /// Fraction by which velocity, acceleration and jerk may exceed their limits (rounding). Default 1e-6.
    pub relative_tolerance: f64,
    /// How far (rad) positions may leave their range. Default 1e-9.
    pub position_tolerance_rad: f64,
    /// Check finite-difference jerk and velocity/acceleration consistency. Default true.
    pub jerk: bool,
    /// Check position/velocity (and, with `jerk`, velocity/acceleration) consistency. Default true.
    pub consistency: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            relative_tolerance: 1e-6,
            position_tolerance_rad: 1e-9,
            jerk: true,
            consistency: true,
        }
    }
}

/// The largest `|value| / limit` over all samples and joints, per quantity (how much of each limit is used).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Utilisation {
    pub velocity: f64,
    pub acceleration: f64,
    /// 0 when jerk was not checked.
    pub jerk: f64,
}

/// Everything the checker found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CheckReport {
    /// Number of samples checked.
    pub samples: usize,
    /// Every violation, in sample order.
    pub violations: Vec<Violation>,
    pub utilisation: Utilisation,
}

impl CheckReport {
    /// Whether nothing was violated.
    pub fn is_ok(&self) -> bool {
        self.violations.is_empty()
    }

    /// The largest [`Violation::ratio`] among violations of `quantity`, if any.
    pub fn worst_ratio(&self, quantity: Quantity) -> Option<f64> {
        self.violations
            .iter()
            .filter(|v| v.quantity == quantity)
            .map(Violation::ratio)
            .reduce(f64::max)
    }

    /// Violation counts per quantity (sorted by quantity).
    pub fn counts(&self) -> BTreeMap<Quantity, usize> {
        let mut counts = BTreeMap::new();
        for v in &self.violations {
            *counts.entry(v.quantity).or_insert(0) += 1;
        }
        counts
    }

    /// Whether every violation is one that slowing down uniformly can cure (velocity, acceleration, jerk
    /// and consistency; not position, time, finiteness or gripper).
    pub fn only_speed_violations(&self) -> bool {
        self.violations.iter().all(|v| {
            matches!(
                v.quantity,
                Quantity::Velocity
                    | Quantity::Acceleration
                    | Quantity::Jerk
                    | Quantity::PositionVelocityConsistency
                    | Quantity::VelocityAccelerationConsistency
            )
        })
    }
}

impl std::fmt::Display for CheckReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_ok() {
            return write!(f, "{} samples, no violations", self.samples);
        }
        let counts: Vec<String> = self
            .counts()
            .iter()
            .map(|(q, n)| format!("{n} {}", q.as_str()))
            .collect();
        write!(
            f,
            "{} samples, {} violations ({})",
            self.samples,
            self.violations.len(),
            counts.join(", ")
        )?;
        if let Some(first) = self.violations.first() {
            write!(f, "; first: {first}")?;
        }
        Ok(())
    }
}

fn sample_is_finite(s: &TrajectorySample) -> bool {
    s.time_s.is_finite()
        && [&s.q, &s.qd, &s.qdd]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
}

/// Checks every sample of `trajectory` against `limits` (see the module documentation for what and with
/// which tolerances) and returns every violation. Never fails: bad input is reported as violations.
pub fn check_trajectory(
    trajectory: &JointTrajectory,
    limits: &JointLimits,
    options: &CheckOptions,
) -> CheckReport {
    let samples = &trajectory.samples;
    let mut report = CheckReport {
        samples: samples.len(),
        ..CheckReport::default()
    };
    let out = &mut report.violations;
    if samples.is_empty() {
        out.push(Violation {
            sample: 0,
            time_s: 0.0,
            joint: None,
            quantity: Quantity::SampleCount,
            value: 0.0,
            limit: 1.0,
        });
        return report;
    }
    let rel = 1.0 + options.relative_tolerance;
    let mut util = Utilisation::default();
    let mut previous: Option<&TrajectorySample> = None;
    for (i, s) in samples.iter().enumerate() {
        let t = s.time_s;
        let mut push = |joint: Option<usize>, quantity, value, limit| {
            out.push(Violation {
                sample: i,
                time_s: t,
                joint,
                quantity,
                value,
                limit,
            })
        };
        if !t.is_finite() {
            push(None, Quantity::Time, t, 0.0);
        }
        for (j, ((&q, &qd), &qdd)) in s.q.iter().zip(&s.qd).zip(&s.qdd).enumerate() {
            for value in [q, qd, qdd] {
                if !value.is_finite() {
                    push(Some(j), Quantity::Finite, value, f64::INFINITY);
                }
            }
            let (Some(&lo), Some(&hi)) = (limits.position_min.get(j), limits.position_max.get(j))
            else {
                continue;
            };
            if q < lo - options.position_tolerance_rad {
                push(Some(j), Quantity::Position, q, lo);
            } else if q > hi + options.position_tolerance_rad {
                push(Some(j), Quantity::Position, q, hi);
            }
            let v_max = limits.velocity.get(j).copied().unwrap_or(f64::NAN);
            let a_max = limits.acceleration.get(j).copied().unwrap_or(f64::NAN);
            if qd.is_finite() {
                util.velocity = util.velocity.max(qd.abs() / v_max);
                if qd.abs() > v_max * rel {
                    push(Some(j), Quantity::Velocity, qd, v_max);
                }
            }
            if qdd.is_finite() {
                util.acceleration = util.acceleration.max(qdd.abs() / a_max);
                if qdd.abs() > a_max * rel {
                    push(Some(j), Quantity::Acceleration, qdd, a_max);
                }
            }
        }
        if let GripperCommand::Width { width_m } = s.gripper {
            if !(width_m >= limits.gripper_width_min_m && width_m <= limits.gripper_width_max_m) {
                let bound = if width_m < limits.gripper_width_min_m {
                    limits.gripper_width_min_m
                } else {
                    limits.gripper_width_max_m
                };
                push(None, Quantity::GripperWidth, width_m, bound);
            }
        }
        if let Some(p) = previous {
            let h = t - p.time_s;
            if p.time_s.is_finite() && t.is_finite() && h <= 0.0 {
                push(None, Quantity::Time, h, 0.0);
            }
            if h > 0.0 && sample_is_finite(p) && sample_is_finite(s) {
                for j in 0..ARM_DOF {
                    let (Some(a_max), Some(j_max)) =
                        (limits.acceleration.get(j), limits.jerk.get(j))
                    else {
                        continue;
                    };
                    let at = |v: &[f64; ARM_DOF]| v.get(j).copied().unwrap_or(0.0);
                    if options.jerk {
                        let jerk = (at(&s.qdd) - at(&p.qdd)) / h;
                        util.jerk = util.jerk.max(jerk.abs() / j_max);
                        if jerk.abs() > j_max * rel {
                            push(Some(j), Quantity::Jerk, jerk, *j_max);
                        }
                    }
                    if options.consistency {
                        let residual = at(&s.q) - at(&p.q) - h * 0.5 * (at(&p.qd) + at(&s.qd));
                        let bound = a_max * rel * h * h / 4.0 + CONSISTENCY_ABS_TOLERANCE;
                        if residual.abs() > bound {
                            push(
                                Some(j),
                                Quantity::PositionVelocityConsistency,
                                residual,
                                bound,
                            );
                        }
                        if options.jerk {
                            let residual =
                                at(&s.qd) - at(&p.qd) - h * 0.5 * (at(&p.qdd) + at(&s.qdd));
                            let bound = j_max * rel * h * h / 4.0 + CONSISTENCY_ABS_TOLERANCE;
                            if residual.abs() > bound {
                                push(
                                    Some(j),
                                    Quantity::VelocityAccelerationConsistency,
                                    residual,
                                    bound,
                                );
                            }
                        }
                    }
                }
            }
        }
        previous = Some(s);
    }
    report.utilisation = util;
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::trajectory::{SegmentKind, TrajectorySample};

    const HOME: [f64; ARM_DOF] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

    /// A smooth, jerk-bounded rest-to-rest move of joint 1 by 0.5 rad in 1 s (a quintic), sampled at 10 ms.
    fn smooth() -> JointTrajectory {
        smooth_sampled(100)
    }

    /// The same quintic sampled with `n` intervals.
    fn smooth_sampled(n: usize) -> JointTrajectory {
        let samples = (0..=n)
            .map(|i| {
                let t = i as f64 / n as f64;
                let s = 10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5);
                let sd = 30.0 * t.powi(2) - 60.0 * t.powi(3) + 30.0 * t.powi(4);
                let sdd = 60.0 * t - 180.0 * t.powi(2) + 120.0 * t.powi(3);
                let mut q = HOME;
                let mut qd = [0.0; ARM_DOF];
                let mut qdd = [0.0; ARM_DOF];
                q[0] += 0.5 * s;
                qd[0] = 0.5 * sd;
                qdd[0] = 0.5 * sdd;
                TrajectorySample {
                    time_s: t,
                    q,
                    qd,
                    qdd,
                    gripper: GripperCommand::Open,
                    segment: Some(SegmentKind::Transit),
                }
            })
            .collect();
        JointTrajectory::new(samples)
    }

    fn check(traj: &JointTrajectory) -> CheckReport {
        check_trajectory(traj, &JointLimits::panda(), &CheckOptions::default())
    }

    fn only(report: &CheckReport, quantity: Quantity) -> Vec<Violation> {
        assert!(!report.is_ok(), "expected a {quantity:?} violation");
        let found: Vec<_> = report
            .violations
            .iter()
            .filter(|v| v.quantity == quantity)
            .cloned()
            .collect();
        assert!(!found.is_empty(), "no {quantity:?} violation in {report}");
        found
    }

    #[test]
    fn a_valid_trajectory_passes() {
        let report = check(&smooth());
        assert!(report.is_ok(), "{report}");
        assert_eq!(report.samples, 101);
        // peak velocity of the quintic: 0.5 * 1.875 rad/s
        assert!((report.utilisation.velocity - 0.9375 / 2.175).abs() < 1e-3);
        assert!(report.utilisation.jerk > 0.0);
    }

    #[test]
    fn position_violation_is_caught() {
        let mut traj = smooth();
        for s in &mut traj.samples {
            s.q[3] += 2.3; // joint 4 is [-3.0718, -0.0698]; the home value -2.356 moves to -0.056
        }
        let v = only(&check(&traj), Quantity::Position);
        assert_eq!(v.len(), 101);
        assert_eq!(v[0].joint, Some(3));
        assert_eq!(v[0].limit, -0.0698);
        assert_eq!(v[0].joint_name(), Some("panda_joint4"));
    }

    #[test]
    fn velocity_acceleration_and_jerk_violations_are_caught() {
        // The same quintic four times as fast: velocity x4, acceleration x16, jerk x64.
        let mut traj = smooth();
        for s in &mut traj.samples {
            s.time_s /= 4.0;
            s.qd[0] *= 4.0;
            s.qdd[0] *= 16.0;
        }
        let report = check(&traj);
        let v = only(&report, Quantity::Velocity);
        assert!(v.iter().all(|v| v.joint == Some(0) && v.limit == 2.175));
        let a = only(&report, Quantity::Acceleration);
        assert!(a.iter().all(|v| v.limit == 15.0));
        // jerk of the slow quintic is at most 0.5 * 60 = 30 rad/s³: x64 = 1920 is still within 7500.
        assert!(report.worst_ratio(Quantity::Jerk).is_none());
        assert!(report.only_speed_violations());
        let worst = report.worst_ratio(Quantity::Velocity).unwrap();
        assert!((worst - 4.0 * 0.9375 / 2.175).abs() < 1e-3, "{worst}");
    }

    #[test]
    fn jerk_violation_is_caught() {
        let mut traj = smooth();
        // Ten times as fast: the quintic's peak jerk of 30 rad/s³ becomes 30000 rad/s³.
        for s in &mut traj.samples {
            s.time_s /= 10.0;
            s.qd[0] *= 10.0;
            s.qdd[0] *= 100.0;
        }
        let report = check(&traj);
        let j = only(&report, Quantity::Jerk);
        assert!(j.iter().all(|v| v.joint == Some(0) && v.limit == 7500.0));
        assert!(j.iter().all(|v| v.value.abs() > 7500.0));
    }

    #[test]
    fn jerk_check_can_be_disabled() {
        // A lone acceleration spike of 8 rad/s² (within joint 3's 10 rad/s²) at 1 ms sampling: 8000 rad/s³
        // against a 5000 rad/s³ limit, and a velocity the acceleration does not explain.
        let mut traj = smooth_sampled(1000);
        traj.samples[500].qdd[2] = 8.0;
        let report = check(&traj);
        only(&report, Quantity::Jerk);
        only(&report, Quantity::VelocityAccelerationConsistency);
        let relaxed = check_trajectory(
            &traj,
            &JointLimits::panda(),
            &CheckOptions {
                jerk: false,
                ..CheckOptions::default()
            },
        );
        assert!(relaxed.is_ok(), "{relaxed}");
    }

    #[test]
    fn non_monotonic_time_is_caught() {
        let mut traj = smooth();
        traj.samples[40].time_s = traj.samples[39].time_s;
        let t = only(&check(&traj), Quantity::Time);
        assert_eq!(t.len(), 1);
        assert_eq!(t[0].sample, 40);
        assert_eq!(t[0].value, 0.0);
    }

    #[test]
    fn non_finite_values_are_caught() {
        let mut traj = smooth();
        traj.samples[7].qd[5] = f64::NAN;
        traj.samples[9].q[1] = f64::INFINITY;
        let report = check(&traj);
        let f = only(&report, Quantity::Finite);
        assert_eq!(f.len(), 2);
        assert_eq!((f[0].sample, f[0].joint), (7, Some(5)));
        assert_eq!((f[1].sample, f[1].joint), (9, Some(1)));
        assert!(!report.only_speed_violations());
    }

    #[test]
    fn position_jump_is_caught_by_consistency() {
        let mut traj = smooth();
        // 1 mrad jump on joint 3 at sample 60: within every limit, but the velocity does not explain it.
        for s in traj.samples.iter_mut().skip(60) {
            s.q[2] += 1e-3;
        }
        let report = check(&traj);
        let c = only(&report, Quantity::PositionVelocityConsistency);
        assert_eq!(c.len(), 1);
        assert_eq!((c[0].sample, c[0].joint), (60, Some(2)));
        assert!((c[0].value - 1e-3).abs() < 1e-9);
    }

    #[test]
    fn velocity_not_matching_motion_is_caught() {
        let mut traj = smooth();
        for s in &mut traj.samples {
            s.qd[0] *= 0.5; // positions move twice as fast as the velocities say
        }
        only(&check(&traj), Quantity::PositionVelocityConsistency);
    }

    #[test]
    fn gripper_out_of_range_and_empty_trajectory_are_caught() {
        let mut traj = smooth();
        traj.samples[3].gripper = GripperCommand::Width { width_m: 0.09 };
        let g = only(&check(&traj), Quantity::GripperWidth);
        assert_eq!((g[0].sample, g[0].limit), (3, 0.08));
        let empty = check(&JointTrajectory::default());
        only(&empty, Quantity::SampleCount);
    }

    #[test]
    fn every_violation_is_reported_and_displayed() {
        let mut traj = smooth();
        traj.samples[10].q[0] = 5.0;
        traj.samples[20].qd[6] = 3.0;
        traj.samples[30].qdd[1] = -8.0;
        let report = check(&traj);
        let counts = report.counts();
        assert_eq!(counts.get(&Quantity::Position), Some(&1));
        assert_eq!(counts.get(&Quantity::Velocity), Some(&1));
        assert_eq!(counts.get(&Quantity::Acceleration), Some(&1));
        let text = report.to_string();
        assert!(
            text.contains("sample 10 (t = 0.1 s) panda_joint1: position 5 violates limit 2.8973"),
            "{text}"
        );
        let v = report
            .violations
            .iter()
            .find(|v| v.quantity == Quantity::Velocity)
            .unwrap();
        assert_eq!(
            (v.sample, v.joint, v.value, v.limit),
            (20, Some(6), 3.0, 2.61)
        );
    }
}
