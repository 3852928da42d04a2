//! Which interactions the operators execute: an interaction mode on a contact of a given geometry (a
//! handle's bar, a panel's face, a rim, a solid body) and, for articulations, a joint kind. Knowledge
//! completion (`crate::complete`) admits only alternatives this table maps to an operator; the others are
//! reported with the rule `no operator`.

use serde::Serialize;

use super::OperatorKind;
use crate::knowledge::InteractionMode;
use crate::scene::{JointKind, Region, RegionKind, Shape};

/// The geometry of a contact patch, as far as the operators care.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactShape {
    /// A bar with an axis (a handle): graspable across the bar.
    Bar,
    /// A planar face with an outward normal (a front or door panel): pushable, not graspable.
    Face,
    /// A thin ring (a cup's rim): graspable across its wall from above.
    Rim,
    /// A solid body (box, sphere, cylinder wall without an axis): graspable around it.
    Solid,
}

impl ContactShape {
    /// The shape of a region, or `None` when it is no contact patch.
    pub fn of(region: &Region) -> Option<ContactShape> {
        if region.kind != RegionKind::ContactPatch {
            return None;
        }
        Some(match region.shape {
            Shape::Box { .. } if region.axis.is_some() => ContactShape::Bar,
            Shape::Rectangle { .. } | Shape::Disc { .. } => ContactShape::Face,
            Shape::Annulus { .. } => ContactShape::Rim,
            Shape::Box { .. }
            | Shape::Cylinder { .. }
            | Shape::CylinderSide { .. }
            | Shape::Sphere { .. } => ContactShape::Solid,
        })
    }

    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            ContactShape::Bar => "bar",
            ContactShape::Face => "face",
            ContactShape::Rim => "rim",
            ContactShape::Solid => "solid",
        }
    }
}

/// The operator that executes `mode` on a contact of shape `shape` moving with a joint of kind `joint`
/// (`None` for a free object), or why none does.
pub fn executing_operator(
    mode: InteractionMode,
    shape: ContactShape,
    joint: Option<JointKind>,
) -> Result<OperatorKind, String> {
    use ContactShape::*;
    use InteractionMode::*;
    match (mode, shape, joint) {
        (GraspTransport, Bar | Rim | Solid, None) => Ok(OperatorKind::GraspTransport),
        // A handle grasped and pulled or pushed along a prismatic axis, or swung along a revolute
        // joint's arc: the grasped-articulation operator follows the handle's pose as the joint moves.
        (GraspedArticulation, Bar, Some(JointKind::Prismatic | JointKind::Revolute)) => {
            Ok(OperatorKind::GraspedArticulation)
        }
        (SurfacePush, Face, Some(JointKind::Prismatic | JointKind::Revolute)) => {
            Ok(OperatorKind::SurfacePush)
        }
        // A push with the closed hand on a handle's outer face, along a prismatic axis.
        (SurfacePush, Bar, Some(JointKind::Prismatic)) => Ok(OperatorKind::SurfacePush),
        (SurfacePush, Bar, Some(JointKind::Revolute)) => Err(
            "a push with the closed hand on a handle of a revolute joint: the handle push is executed along \
             a prismatic axis only (a swinging door is pushed on its panel or swung by its grasped handle)"
                .into(),
        ),
        (mode, shape, joint) => Err(format!(
            "no operator executes {} on a {} contact{}",
            mode.name(),
            shape.name(),
            match joint {
                Some(k) => format!(" moving with a {k:?} joint").to_lowercase(),
                None => " of a free object".into(),
            }
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_admits_the_handle_push_and_the_swing_and_names_the_missing_ones() {
        use ContactShape::*;
        use InteractionMode::*;
        let p = Some(JointKind::Prismatic);
        let r = Some(JointKind::Revolute);
        assert_eq!(
            executing_operator(GraspedArticulation, Bar, p),
            Ok(OperatorKind::GraspedArticulation)
        );
        assert_eq!(
            executing_operator(SurfacePush, Face, r),
            Ok(OperatorKind::SurfacePush)
        );
        assert_eq!(
            executing_operator(GraspTransport, Rim, None),
            Ok(OperatorKind::GraspTransport)
        );
        assert_eq!(
            executing_operator(GraspedArticulation, Bar, r),
            Ok(OperatorKind::GraspedArticulation),
            "grasp-and-swing"
        );
        assert_eq!(
            executing_operator(SurfacePush, Bar, p),
            Ok(OperatorKind::SurfacePush),
            "a handle push"
        );
        let swing_push = executing_operator(SurfacePush, Bar, r).unwrap_err();
        assert!(swing_push.contains("revolute"), "{swing_push}");
        assert!(executing_operator(GraspedArticulation, Face, p).is_err());
        assert!(executing_operator(GraspTransport, Face, None).is_err());
    }
}
