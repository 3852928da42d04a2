//! The Franka Panda's joint limits as data ([`JointLimits`], its values from [`crate::robot`]), scaling of
//! those limits, and clamp-or-reject of a start state. Units: radians, rad/s, rad/s², rad/s³, metres.
//! Arrays are indexed by arm joint, `panda_joint1` first.

use serde::{Deserialize, Serialize};

use crate::robot::{self, ARM_DOF, JOINT_NAMES};

/// One value per arm joint, `panda_joint1` first.
pub type JointVector = [f64; ARM_DOF];

/// How far (radians) outside a position limit a start state may be and still be clamped onto it.
pub const CLAMP_TOLERANCE_RAD: f64 = 1e-6;

/// Per-joint kinematic limits of an arm plus its gripper's width range. Velocity, acceleration and jerk
/// limits are symmetric magnitudes (`|qd| <= velocity`, ...).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    /// Lower position limit per joint, rad.
    pub position_min: JointVector,
    /// Upper position limit per joint, rad.
    pub position_max: JointVector,
    /// Velocity limit per joint, rad/s.
    pub velocity: JointVector,
    /// Acceleration limit per joint, rad/s².
    pub acceleration: JointVector,
    /// Jerk limit per joint, rad/s³.
    pub jerk: JointVector,
    /// Smallest gripper width (fully closed), m.
    pub gripper_width_min_m: f64,
    /// Largest gripper width (fully open), m.
    pub gripper_width_max_m: f64,
}

/// Factors in (0, 1] applied to the velocity, acceleration and jerk limits (plan at, say, 50 % of the
/// velocity limit). Position limits are never scaled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LimitScaling {
    pub velocity: f64,
    pub acceleration: f64,
    pub jerk: f64,
}

impl Default for LimitScaling {
    fn default() -> Self {
        Self::uniform(1.0)
    }
}

impl LimitScaling {
    /// The same factor for velocity, acceleration and jerk.
    pub fn uniform(factor: f64) -> Self {
        Self {
            velocity: factor,
            acceleration: factor,
            jerk: factor,
        }
    }
}

/// One joint value outside its position range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutOfRange {
    /// URDF joint name.
    pub joint: &'static str,
    /// The value given, rad.
    pub value: f64,
    pub min: f64,
    pub max: f64,
}

impl std::fmt::Display for OutOfRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} = {} rad is outside [{}, {}]",
            self.joint, self.value, self.min, self.max
        )
    }
}

/// Errors of limit handling.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LimitsError {
    /// One or more joints of a state are outside their range by more than [`CLAMP_TOLERANCE_RAD`] (or not
    /// finite); every offending joint is listed.
    #[error("joint state out of limits: {}", list(.joints))]
    OutOfRange { joints: Vec<OutOfRange> },
    /// A scaling factor is not in (0, 1].
    #[error("{quantity} scaling factor {factor} is not in (0, 1]")]
    InvalidScaling { quantity: &'static str, factor: f64 },
    /// A limit is not finite and positive, or a position range is empty.
    #[error("invalid {quantity} limit for {joint}: {value}")]
    InvalidLimit {
        quantity: &'static str,
        joint: &'static str,
        value: f64,
    },
}

fn list(joints: &[OutOfRange]) -> String {
    joints
        .iter()
        .map(|j| j.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

impl JointLimits {
    /// The Franka Emika Panda's limits.
    pub fn panda() -> Self {
        Self {
            position_min: robot::POSITION_MIN_RAD,
            position_max: robot::POSITION_MAX_RAD,
            velocity: robot::VELOCITY_RAD_S,
            acceleration: robot::ACCELERATION_RAD_S2,
            jerk: robot::JERK_RAD_S3,
            gripper_width_min_m: 0.0,
            gripper_width_max_m: robot::GRIPPER_MAX_WIDTH_M,
        }
    }

    /// These limits with velocity, acceleration and jerk multiplied by `scaling`'s factors.
    ///
    /// Errors: [`LimitsError::InvalidScaling`] for a factor outside (0, 1] (or not finite).
    pub fn scaled(&self, scaling: LimitScaling) -> Result<Self, LimitsError> {
        for (quantity, factor) in [
            ("velocity", scaling.velocity),
            ("acceleration", scaling.acceleration),
            ("jerk", scaling.jerk),
        ] {
            if !(factor > 0.0 && factor <= 1.0) {
                return Err(LimitsError::InvalidScaling { quantity, factor });
            }
        }
        let scale = |v: &JointVector, k: f64| v.map(|x| x * k);
        Ok(Self {
            velocity: scale(&self.velocity, scaling.velocity),
            acceleration: scale(&self.acceleration, scaling.acceleration),
            jerk: scale(&self.jerk, scaling.jerk),
            ..self.clone()
        })
    }

    /// Checks that every limit is finite and positive and every position range non-empty.
    ///
    /// Errors: [`LimitsError::InvalidLimit`] for the first bad value.
    pub fn validate(&self) -> Result<(), LimitsError> {
        for (i, joint) in JOINT_NAMES.iter().enumerate() {
            let (Some(&lo), Some(&hi)) = (self.position_min.get(i), self.position_max.get(i))
            else {
                continue;
            };
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(LimitsError::InvalidLimit {
                    quantity: "position range",
                    joint,
                    value: hi - lo,
                });
            }
            for (quantity, v) in [
                ("velocity", &self.velocity),
                ("acceleration", &self.acceleration),
                ("jerk", &self.jerk),
            ] {
                let value = v.get(i).copied().unwrap_or(f64::NAN);
                if !(value.is_finite() && value > 0.0) {
                    return Err(LimitsError::InvalidLimit {
                        quantity,
                        joint,
                        value,
                    });
                }
            }
        }
        if !(self.gripper_width_min_m.is_finite()
            && self.gripper_width_max_m.is_finite()
            && self.gripper_width_min_m <= self.gripper_width_max_m)
        {
            return Err(LimitsError::InvalidLimit {
                quantity: "gripper width range",
                joint: "gripper",
                value: self.gripper_width_max_m - self.gripper_width_min_m,
            });
        }
        Ok(())
    }

    /// Whether every joint of `q` is within its position range (no tolerance).
    pub fn contains(&self, q: &JointVector) -> bool {
        self.out_of_range(q, 0.0).is_empty()
    }

    /// The joints of `q` further than `tolerance` (rad) outside their range, or not finite.
    pub fn out_of_range(&self, q: &JointVector, tolerance: f64) -> Vec<OutOfRange> {
        let mut bad = Vec::new();
        for (i, &joint) in JOINT_NAMES.iter().enumerate() {
            let (Some(&value), Some(&min), Some(&max)) =
                (q.get(i), self.position_min.get(i), self.position_max.get(i))
            else {
                continue;
            };
            if !value.is_finite() || value < min - tolerance || value > max + tolerance {
                bad.push(OutOfRange {
                    joint,
                    value,
                    min,
                    max,
                });
            }
        }
        bad
    }

    /// Clamp-or-reject of a start state: joint values within [`CLAMP_TOLERANCE_RAD`] outside a limit are
    /// clamped onto it; any further out (or not finite) reject the state.
    ///
    /// Errors: [`LimitsError::OutOfRange`] naming every offending joint and its value.
    pub fn clamp_start(&self, q: &JointVector) -> Result<JointVector, LimitsError> {
        let bad = self.out_of_range(q, CLAMP_TOLERANCE_RAD);
        if !bad.is_empty() {
            return Err(LimitsError::OutOfRange { joints: bad });
        }
        let mut out = *q;
        for ((v, &lo), &hi) in out
            .iter_mut()
            .zip(&self.position_min)
            .zip(&self.position_max)
        {
            *v = v.clamp(lo, hi);
        }
        Ok(out)
    }

    /// A gripper width clamped into the gripper's range, m.
    pub fn clamp_gripper_width(&self, width_m: f64) -> f64 {
        width_m.clamp(self.gripper_width_min_m, self.gripper_width_max_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panda_limits_match_the_datasheet() {
        let l = JointLimits::panda();
        l.validate().unwrap();
        assert_eq!(l.position_min[3], -3.0718);
        assert_eq!(l.position_max[3], -0.0698);
        assert_eq!(l.position_min[5], -0.0175);
        assert_eq!(l.position_max[5], 3.7525);
        assert_eq!(l.velocity[4], 2.61);
        assert_eq!(l.acceleration[1], 7.5);
        assert_eq!(l.jerk[6], 10000.0);
        assert_eq!(l.gripper_width_max_m, 0.08);
        for i in 0..ARM_DOF {
            assert!(l.position_min[i] < l.position_max[i]);
            // Franka's jerk limits are 500 times its acceleration limits on every joint.
            assert!((l.jerk[i] / l.acceleration[i] - 500.0).abs() < 1e-9);
        }
    }

    #[test]
    fn scaling_multiplies_velocity_acceleration_jerk_only() {
        let l = JointLimits::panda();
        let s = l
            .scaled(LimitScaling {
                velocity: 0.5,
                acceleration: 0.25,
                jerk: 0.1,
            })
            .unwrap();
        assert_eq!(s.position_min, l.position_min);
        assert_eq!(s.position_max, l.position_max);
        assert!((s.velocity[0] - 1.0875).abs() < 1e-12);
        assert!((s.acceleration[1] - 1.875).abs() < 1e-12);
        assert!((s.jerk[5] - 1000.0).abs() < 1e-9);
        for bad in [0.0, -0.5, 1.5, f64::NAN] {
            let err = l.scaled(LimitScaling::uniform(bad)).unwrap_err();
            assert!(matches!(
                err,
                LimitsError::InvalidScaling {
                    quantity: "velocity",
                    ..
                }
            ));
        }
        let err = l
            .scaled(LimitScaling {
                jerk: 2.0,
                ..LimitScaling::default()
            })
            .unwrap_err();
        assert!(
            matches!(err, LimitsError::InvalidScaling { quantity: "jerk", factor } if factor == 2.0)
        );
    }

    #[test]
    fn start_within_tolerance_is_clamped() {
        let l = JointLimits::panda();
        let mut q = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        q[0] = 2.8973 + 5e-7;
        q[3] = -0.0698 + 1e-7;
        q[5] = -0.0175 - 9e-7;
        let c = l.clamp_start(&q).unwrap();
        assert_eq!(c[0], 2.8973);
        assert_eq!(c[3], -0.0698);
        assert_eq!(c[5], -0.0175);
        assert_eq!(c[1], 0.0);
        assert!(l.contains(&c));
        assert!(!l.contains(&q));
    }

    #[test]
    fn start_beyond_tolerance_is_rejected_naming_every_joint() {
        let l = JointLimits::panda();
        let q = [0.0, 1.8, 0.0, 0.1, 0.0, 1.5, f64::NAN];
        let err = l.clamp_start(&q).unwrap_err();
        let LimitsError::OutOfRange { joints } = &err else {
            panic!("wrong error {err:?}");
        };
        let names: Vec<_> = joints.iter().map(|j| j.joint).collect();
        assert_eq!(names, ["panda_joint2", "panda_joint4", "panda_joint7"]);
        assert_eq!(joints[0].value, 1.8);
        let text = err.to_string();
        assert!(text.contains("panda_joint2 = 1.8 rad"), "{text}");
        assert!(text.contains("panda_joint4 = 0.1 rad"), "{text}");
        // 2e-6 beyond is too far to clamp.
        let mut q = [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0];
        q[2] = -2.8973 - 2e-6;
        assert!(l.clamp_start(&q).is_err());
    }

    #[test]
    fn validate_rejects_bad_limits() {
        let mut l = JointLimits::panda();
        l.velocity[2] = 0.0;
        assert!(matches!(
            l.validate(),
            Err(LimitsError::InvalidLimit {
                quantity: "velocity",
                joint: "panda_joint3",
                ..
            })
        ));
        let mut l = JointLimits::panda();
        l.position_min[0] = 3.0;
        assert!(l.validate().is_err());
        assert_eq!(JointLimits::panda().clamp_gripper_width(0.1), 0.08);
    }

    #[test]
    fn limits_round_trip_through_json() {
        let l = JointLimits::panda();
        let text = serde_json::to_string(&l).unwrap();
        let back: JointLimits = serde_json::from_str(&text).unwrap();
        assert_eq!(back, l);
    }
}
