//! Waypoint constructors: the operators' geometry turned into the planning contract's steps.
//!
//! - Transport: object waypoints from the motion reference `^bT_o(t)` retargeted to the target reference's
//!   dimensions and mapped into its frame, `^WT_o(t) = ^WT_b ^bT_o(t)`, then adapted to the sampled grasp
//!   and placement by a correction that blends from `start * ^WT_o(t0)^-1` to `goal * ^WT_o(tN)^-1` along
//!   the clip (so the path starts at the object's pose and ends at the sampled placement). The planner
//!   maps each to a TCP target with eq. 2, `^WT_e = ^WT_o ^oT_e(g)`. Without a fitting reference: a straight
//!   lift, transfer and descent.
//! - Articulation: TCP poses rigidly attached to the contact on the moving part (a handle grasp or a panel
//!   push at a sampled contact position), at joint values from start to goal, from the part's frame, its
//!   outward normal and the joint's axis.
//!
//! World frame W; metres, radians; TCP convention of [`crate::plan::request`].

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::motion::{interpolate, MotionClip, MotionError};
use crate::scene::{Layout, QueryError, SceneIndex};

/// Where a transport's object waypoints came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum WaypointSource {
    /// The motion reference, retargeted (eq. 2).
    Reference { motion: String },
    /// Straight lift, transfer and descent (no fitting reference).
    Straight { reason: String },
}

/// Why a motion reference could not be turned into transport waypoints.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WaypointError {
    /// The clip could not be retargeted to the target reference's extent.
    #[error(transparent)]
    Retarget(#[from] MotionError),
    #[error("the clip has no samples")]
    NoSamples,
}

/// Most object waypoints of a transport (count; interior samples of the clip are thinned to fit).
pub const MAX_OBJECT_WAYPOINTS: usize = 8;

/// The object waypoints of a transport, from after the lift to the pre-place pose (the last, `lift_m`
/// above the goal). With a clip: its samples retargeted from the source reference extent to
/// `target_extent_m`, mapped by `world_from_reference`, corrected to start at `start` and end at `goal`
/// (a translation offset and a rotation about the object's origin, each blended linearly along the clip),
/// the interior thinned to [`MAX_OBJECT_WAYPOINTS`] - 1 and kept at least `lift_m` above the lower of
/// start and goal. Without: a point above the start, the midpoint raised, and the pre-place pose.
pub fn transport_waypoints(
    clip: Option<(&MotionClip, &Isometry3<f64>, &Vector3<f64>)>,
    start: &Isometry3<f64>,
    goal: &Isometry3<f64>,
    lift_m: f64,
) -> Result<Vec<Isometry3<f64>>, WaypointError> {
    let pre_place = Translation3::new(0.0, 0.0, lift_m) * goal;
    let floor = start.translation.z.min(goal.translation.z) + lift_m;
    let Some((clip, world_from_reference, target_extent)) = clip else {
        let lifted = Translation3::new(0.0, 0.0, lift_m) * start;
        let mut mid = interpolate(&lifted, &pre_place, 0.5);
        mid.translation.z = lifted.translation.z.max(pre_place.translation.z) + 0.5 * lift_m;
        return Ok(vec![lifted, mid, pre_place]);
    };
    let series = clip
        .reference_from_object
        .retargeted(&clip.reference_extent_m, target_extent)?;
    let world: Vec<Isometry3<f64>> = series
        .samples()
        .iter()
        .map(|s| world_from_reference * s.pose)
        .collect();
    let (Some(first), Some(last)) = (world.first(), world.last()) else {
        return Err(WaypointError::NoSamples);
    };
    // Translation offsets and rotation corrections, blended along the clip (rotations are corrected about
    // the object's own origin, so a yaw difference does not swing the path about the world origin).
    let dt0 = start.translation.vector - first.translation.vector;
    let dt1 = goal.translation.vector - last.translation.vector;
    let r0 = start.rotation * first.rotation.inverse();
    let r1 = goal.rotation * last.rotation.inverse();
    let n = world.len();
    let interior: Vec<usize> = (1..n.saturating_sub(1)).collect();
    let keep = MAX_OBJECT_WAYPOINTS.saturating_sub(1);
    let picked: Vec<usize> = if interior.len() <= keep {
        interior
    } else {
        (0..keep)
            .filter_map(|k| interior.get((k * interior.len() + interior.len() / 2) / keep))
            .copied()
            .collect()
    };
    let mut out = Vec::new();
    for i in picked {
        let Some(w) = world.get(i) else { continue };
        let u = i as f64 / (n - 1).max(1) as f64;
        let rc = interpolate(
            &Isometry3::from_parts(Translation3::identity(), r0),
            &Isometry3::from_parts(Translation3::identity(), r1),
            u,
        )
        .rotation;
        let mut t = w.translation.vector + dt0.lerp(&dt1, u);
        if t.z < floor {
            t.z = floor;
        }
        out.push(Isometry3::from_parts(
            Translation3::from(t),
            rc * w.rotation,
        ));
    }
    out.push(pre_place);
    Ok(out)
}

/// A TCP pose at a contact: origin at `contact` (part frame), z (approach) against the outward `normal`,
/// y (closing) across `axis` (a handle's bar; any direction perpendicular to z otherwise).
pub fn contact_frame(
    contact: &Point3<f64>,
    normal: &Vector3<f64>,
    axis: Option<&Vector3<f64>>,
) -> Isometry3<f64> {
    let z = -normal.normalize();
    let a = axis.copied().unwrap_or_else(|| {
        // Any direction not parallel to z.
        if z.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        }
    });
    let y = z.cross(&a).try_normalize(1e-9).unwrap_or_else(|| {
        let alt = if z.y.abs() < 0.9 {
            Vector3::y()
        } else {
            Vector3::z()
        };
        z.cross(&alt).normalize()
    });
    let x = y.cross(&z);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(contact.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Other admissible grips at an articulation contact, as rotations of the TCP about its own origin (see
/// [`crate::plan::request::ArticulateStep::contact_alternatives`]): half a turn about the approach axis
/// (the hand is symmetric), then tilts of the approach axis by 90 % and 45 % of `tolerance_rad` in eight
/// directions (about the TCP's x axis, along a handle's bar, its y axis, across it, and the diagonals: each
/// keeps a bar between the fingers), each with and without the half turn. With `free_roll` (a push: no
/// handle to keep between the fingers) quarter turns about the approach axis are added too. The approach
/// axis of every alternative is within `0.9 * tolerance_rad` of the nominal one; the nominal grip
/// itself is not in the list.
pub fn contact_alternatives(tolerance_rad: f64, free_roll: bool) -> Vec<UnitQuaternion<f64>> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let rolls: Vec<f64> = if free_roll {
        vec![0.0, PI, FRAC_PI_2, -FRAC_PI_2]
    } else {
        vec![0.0, PI]
    };
    let tol = if tolerance_rad.is_finite() {
        tolerance_rad.clamp(0.0, FRAC_PI_2)
    } else {
        0.0
    };
    let mut tilts = vec![(0.0, 0.0)];
    if tol > 1e-6 {
        for fraction in [0.9, 0.45] {
            for k in 0..8 {
                let dir = k as f64 * FRAC_PI_4;
                tilts.push((fraction * tol, dir));
            }
        }
    }
    let mut out = Vec::new();
    for (angle, dir) in tilts {
        // A tilt about the axis (cos dir, sin dir, 0) of the TCP frame.
        let tilt = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(dir.cos(), dir.sin(), 0.0)),
            angle,
        );
        for &roll in &rolls {
            if angle == 0.0 && roll == 0.0 {
                continue;
            }
            out.push(tilt * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll));
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
/// The TCP path of an articulation: `part_from_tcp` held fixed on the moving part while the joint goes from
/// `q_start` to `q_goal` in steps of at most `step` (m or rad), with the joint value at each pose.
pub fn articulation_path(
    index: &SceneIndex,
    layout: &Layout,
    entity: &str,
    joint: &str,
    part: &str,
    part_from_tcp: &Isometry3<f64>,
    q_start: f64,
    q_goal: f64,
    step: f64,
) -> Result<Vec<(f64, Isometry3<f64>)>, QueryError> {
    let n = ((q_goal - q_start).abs() / step.max(1e-6)).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| {
            let q = q_start + (q_goal - q_start) * k as f64 / n as f64;
            let at = layout.with_joint(entity, joint, q);
            let world_from_part = index.world_from_part(&at, entity, part)?;
            Ok((q, world_from_part * part_from_tcp))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_frame_approaches_against_the_normal_and_closes_across_the_bar() {
        let f = contact_frame(
            &Point3::new(0.1, 0.0, 0.2),
            &Vector3::x(),
            Some(&Vector3::y()),
        );
        let z = f.rotation * Vector3::z();
        let y = f.rotation * Vector3::y();
        assert!((z + Vector3::x()).norm() < 1e-12);
        assert!(y.dot(&Vector3::y()).abs() < 1e-12, "closing across the bar");
        assert!((f.translation.vector - Vector3::new(0.1, 0.0, 0.2)).norm() < 1e-12);
    }

    #[test]
    fn contact_alternatives_stay_in_the_cone_and_keep_a_bar_between_the_fingers() {
        let tol = 0.3;
        let grasp = contact_alternatives(tol, false);
        let push = contact_alternatives(tol, true);
        assert_eq!(grasp.len(), 2 * 17 - 1);
        assert_eq!(push.len(), 4 * 17 - 1);
        for r in grasp.iter().chain(&push) {
            let z = r * Vector3::z();
            let angle = z.dot(&Vector3::z()).clamp(-1.0, 1.0).acos();
            assert!(angle <= 0.9 * tol + 1e-9, "tilt {angle}");
            assert!(r.angle() > 1e-9, "the nominal grip is not an alternative");
        }
        // A handle's bar lies along the TCP's x axis: every grasp alternative keeps it (up to sign) across
        // the closing axis y, within the tilt.
        for r in &grasp {
            let bar = r.inverse() * Vector3::x();
            assert!(bar.y.abs() <= (0.9 * tol).sin() + 1e-9, "{bar:?}");
        }
        assert!(
            contact_alternatives(0.0, false).len() == 1,
            "only the half turn"
        );
        assert_eq!(contact_alternatives(f64::NAN, true).len(), 3);
    }

    #[test]
    fn straight_waypoints_end_above_the_goal() {
        let start = Isometry3::translation(0.4, 0.2, 0.0);
        let goal = Isometry3::translation(0.6, -0.1, 0.17);
        let w = transport_waypoints(None, &start, &goal, 0.1).unwrap();
        assert_eq!(w.len(), 3);
        let last = w.last().unwrap();
        assert!((last.translation.vector - Vector3::new(0.6, -0.1, 0.27)).norm() < 1e-12);
        assert!(w.iter().all(|p| p.translation.z >= 0.1 - 1e-12));
    }
}
