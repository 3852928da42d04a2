//! Approach cones (the paper's eq. 1, after CAPGrasp): a unit direction `d` in the robot-base (world) frame
//! and a half angle `alpha`; a grasp whose unit pre-grasp-to-contact direction `u(g)` (the TCP z axis)
//! satisfies `u^T d >= cos(alpha)` is admitted. The named rules (`top_down`, `side`, `part_frame`,
//! `surface_normal`) resolve to a cone once the target's pose in the world is known.

use nalgebra::{Isometry3, Unit, Vector3};

/// Errors building a cone.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConeError {
    #[error("approach direction {direction:?} has no length (or is not finite)")]
    ZeroDirection { direction: [f64; 3] },
    #[error("approach half angle {half_angle_rad} rad is outside [0, pi]")]
    BadHalfAngle { half_angle_rad: f64 },
    #[error(
        "side approach is undefined: the target at {target:?} lies (within 1 mm) straight above or below \
         the robot base, so there is no horizontal base-to-target direction"
    )]
    NoHorizontalDirection { target: [f64; 3] },
}

/// An approach cone in the world (robot-base) frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ApproachCone {
    /// Unit approach direction `d` (the direction the gripper moves in, from pre-grasp to contact).
    pub direction: Unit<Vector3<f64>>,
    /// Angular tolerance `alpha`, radians, in `[0, pi]`.
    pub half_angle_rad: f64,
}

impl ApproachCone {
    /// A cone about `direction` (normalised here). Errors for a zero or non-finite direction or a half
    /// angle outside `[0, pi]`.
    pub fn new(direction: Vector3<f64>, half_angle_rad: f64) -> Result<ApproachCone, ConeError> {
        if !(0.0..=std::f64::consts::PI).contains(&half_angle_rad) {
            return Err(ConeError::BadHalfAngle { half_angle_rad });
        }
        let norm = direction.norm();
        if !(norm > 1e-12 && norm.is_finite()) {
            return Err(ConeError::ZeroDirection {
                direction: direction.into(),
            });
        }
        Ok(ApproachCone {
            direction: Unit::new_unchecked(direction / norm),
            half_angle_rad,
        })
    }

    /// Top-down: the approach follows gravity, `d = -z` of the world.
    pub fn from_gravity(half_angle_rad: f64) -> Result<ApproachCone, ConeError> {
        ApproachCone::new(-Vector3::z(), half_angle_rad)
    }

    /// Along an axis of a part frame: `d = R(world_from_part) * axis_in_part`.
    pub fn from_part_axis(
        world_from_part: &Isometry3<f64>,
        axis_in_part: &Vector3<f64>,
        half_angle_rad: f64,
    ) -> Result<ApproachCone, ConeError> {
        ApproachCone::new(world_from_part.rotation * axis_in_part, half_angle_rad)
    }

    /// Against a surface: the gripper moves opposite the surface's outward normal (world frame), `d = -n`.
    pub fn from_surface_normal(
        outward_normal_world: &Vector3<f64>,
        half_angle_rad: f64,
    ) -> Result<ApproachCone, ConeError> {
        ApproachCone::new(-outward_normal_world, half_angle_rad)
    }

    /// Horizontal, from the robot base (the world origin) towards `target_world`, projected onto the
    /// horizontal plane. Errors when the target is within 1 mm of the vertical through the base.
    pub fn side_towards(
        target_world: &nalgebra::Point3<f64>,
        half_angle_rad: f64,
    ) -> Result<ApproachCone, ConeError> {
        let horizontal = Vector3::new(target_world.x, target_world.y, 0.0);
        if horizontal.norm() < 1e-3 {
            return Err(ConeError::NoHorizontalDirection {
                target: target_world.coords.into(),
            });
        }
        ApproachCone::new(horizontal, half_angle_rad)
    }

    /// Eq. 1: whether the approach direction `u` (world frame, any positive length) satisfies
    /// `u^T d >= cos(alpha)`. A zero or non-finite `u` is not admitted.
    pub fn admits(&self, u: &Vector3<f64>) -> bool {
        let norm = u.norm();
        if !(norm > 1e-12 && norm.is_finite()) {
            return false;
        }
        u.dot(&self.direction) >= self.half_angle_rad.cos() * norm
    }

    /// The angle between `u` and the cone's axis, radians (`pi` for a zero `u`).
    pub fn angle_to(&self, u: &Vector3<f64>) -> f64 {
        let norm = u.norm();
        if norm.is_nan() || norm <= 1e-12 {
            return std::f64::consts::PI;
        }
        (u.dot(&self.direction) / norm).clamp(-1.0, 1.0).acos()
    }
}

/// A named approach rule, resolved against the pose of its target (`world_from_target`: the object for
/// `top_down` / `side`, the part frame for `part_frame` / `surface_normal`). Serialised as
/// `{"rule": "top_down", "half_angle_rad": 0.5}` etc.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum ApproachRule {
    /// `d = -z` (gravity), independent of the target.
    TopDown { half_angle_rad: f64 },
    /// Horizontal, from the robot base towards the target's origin.
    Side { half_angle_rad: f64 },
    /// Along `axis` of the target (part) frame.
    PartFrame {
        axis: Vector3<f64>,
        half_angle_rad: f64,
    },
    /// Opposite the outward `normal` given in the target (part) frame.
    SurfaceNormal {
        normal: Vector3<f64>,
        half_angle_rad: f64,
    },
}

impl ApproachRule {
    /// The rule's name: `top_down`, `side`, `part_frame` or `surface_normal`.
    pub fn name(&self) -> &'static str {
        match self {
            ApproachRule::TopDown { .. } => "top_down",
            ApproachRule::Side { .. } => "side",
            ApproachRule::PartFrame { .. } => "part_frame",
            ApproachRule::SurfaceNormal { .. } => "surface_normal",
        }
    }

    /// Whether both rules are of the same kind (the same name), whatever their directions and angles.
    pub fn same_kind(&self, other: &ApproachRule) -> bool {
        std::mem::discriminant(self) == std::mem::discriminant(other)
    }

    /// The cone this rule gives for a target at `world_from_target`.
    pub fn resolve(&self, world_from_target: &Isometry3<f64>) -> Result<ApproachCone, ConeError> {
        match *self {
            ApproachRule::TopDown { half_angle_rad } => ApproachCone::from_gravity(half_angle_rad),
            ApproachRule::Side { half_angle_rad } => ApproachCone::side_towards(
                &nalgebra::Point3::from(world_from_target.translation.vector),
                half_angle_rad,
            ),
            ApproachRule::PartFrame {
                axis,
                half_angle_rad,
            } => ApproachCone::from_part_axis(world_from_target, &axis, half_angle_rad),
            ApproachRule::SurfaceNormal {
                normal,
                half_angle_rad,
            } => ApproachCone::from_surface_normal(
                &(world_from_target.rotation * normal),
                half_angle_rad,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Translation3, UnitQuaternion};
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn admits_is_eq_1() {
        let c = ApproachCone::from_gravity(0.3).unwrap();
        assert!(c.admits(&Vector3::new(0.0, 0.0, -2.0)));
        // Just inside and just outside 0.3 rad from -z.
        assert!(c.admits(&Vector3::new(0.299f64.sin(), 0.0, -0.299f64.cos())));
        assert!(!c.admits(&Vector3::new(0.301f64.sin(), 0.0, -0.301f64.cos())));
        assert!(!c.admits(&Vector3::zeros()));
        assert!((c.angle_to(&Vector3::x()) - FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn constructors_resolve_the_documented_directions() {
        let part = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2),
        );
        let c = ApproachCone::from_part_axis(&part, &Vector3::x(), 0.1).unwrap();
        assert!((c.direction.into_inner() - Vector3::y()).norm() < 1e-12);
        let c = ApproachCone::from_surface_normal(&Vector3::new(0.0, 0.0, 3.0), 0.1).unwrap();
        assert!((c.direction.into_inner() + Vector3::z()).norm() < 1e-12);
        let c = ApproachCone::side_towards(&Point3::new(0.3, 0.4, 0.2), 0.2).unwrap();
        assert!((c.direction.into_inner() - Vector3::new(0.6, 0.8, 0.0)).norm() < 1e-12);
        assert!(matches!(
            ApproachCone::side_towards(&Point3::new(0.0, 0.0, 0.5), 0.2),
            Err(ConeError::NoHorizontalDirection { .. })
        ));
        assert!(matches!(
            ApproachCone::new(Vector3::zeros(), 0.1),
            Err(ConeError::ZeroDirection { .. })
        ));
        assert!(matches!(
            ApproachCone::new(Vector3::x(), -0.1),
            Err(ConeError::BadHalfAngle { .. })
        ));
    }

    #[test]
    fn rules_resolve_and_round_trip_through_json() {
        let object = Isometry3::translation(0.0, -0.5, 0.1);
        let side = ApproachRule::Side {
            half_angle_rad: 0.4,
        };
        let c = side.resolve(&object).unwrap();
        assert!((c.direction.into_inner() + Vector3::y()).norm() < 1e-12);
        let part = Isometry3::from_parts(
            Translation3::new(0.5, 0.0, 0.3),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
        );
        // Outward normal +x of the part becomes -z in the world; the approach is +z (from below).
        let n = ApproachRule::SurfaceNormal {
            normal: Vector3::x(),
            half_angle_rad: 0.2,
        };
        let c = n.resolve(&part).unwrap();
        assert!((c.direction.into_inner() - Vector3::z()).norm() < 1e-12);
        let json = serde_json::to_string(&side).unwrap();
        assert_eq!(json, r#"{"rule":"side","half_angle_rad":0.4}"#);
        let back: ApproachRule = serde_json::from_str(&json).unwrap();
        assert_eq!(back, side);
        assert_eq!(
            ApproachRule::TopDown {
                half_angle_rad: 0.1
            }
            .name(),
            "top_down"
        );
    }
}
