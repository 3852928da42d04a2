//! The parallel-jaw gripper as the samplers see it: its usable aperture and a few oriented boxes (hand body,
//! two fingers) in the TCP frame (`panda_hand_tcp`: z = approach, from the gripper towards the object; y =
//! closing direction; origin between the finger pads, 0.1034 m beyond `panda_hand`). Metres.
//!
//! The Panda numbers come from the bounding boxes of the collision meshes of example-robot-data's
//! `panda.urdf` (`hand.obj`: x +-0.0316, y -0.104..0.1004, z -0.026..0.066 in `panda_hand`; `finger.obj`:
//! x +-0.0105, y 0..0.0264, z 0..0.0538 from the finger joint at z = 0.0584), moved into the TCP frame: the
//! hand spans z -0.129..-0.037, the fingers z -0.045..+0.0088 (their tips reach 8.8 mm past the TCP), and
//! the pads (the last ~0.018 m of the fingers) are centred on the TCP's plane.

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Vector3};

use super::collide::Obb;

/// Aperture and collision boxes of a parallel-jaw gripper (defaults: the Franka Panda hand).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GripperModel {
    /// Largest finger opening, metres (Panda: 0.08).
    pub max_aperture_m: f64,
    /// Kept free of the largest opening (m): grasp widths must be `<= max_aperture_m - aperture_margin_m`.
    pub aperture_margin_m: f64,
    /// Smallest accepted grasp width, metres.
    pub min_width_m: f64,
    /// Centre of the hand body in the TCP frame, metres (Panda: 0.083 m behind the TCP, along -z).
    pub hand_center_tcp: Vector3<f64>,
    /// Half extents of the hand body along TCP x (across the fingers), y (closing) and z (approach), metres.
    pub hand_half_extents: Vector3<f64>,
    /// Finger length along z, metres; the fingers span `z = tip - length ..= tip` with `tip` below.
    pub finger_length_m: f64,
    /// How far the fingertips reach beyond the TCP along +z, metres (Panda: 0.0088).
    pub finger_tip_beyond_tcp_m: f64,
    /// Finger size along x (the pad's width), metres.
    pub finger_width_m: f64,
    /// Finger thickness along y outward from the contact, metres.
    pub finger_thickness_m: f64,
    /// The fingers' collision boxes start this far outside the contacts (metres), so that a pad resting on a
    /// slightly curved or tilted surface is not counted as cutting it.
    pub contact_clearance_m: f64,
    /// How far behind the TCP (along -z) the pad centres lie, metres; the TCP is placed this far beyond the
    /// contacts' midpoint so the pads are centred on the contacts (Panda: 0, the TCP is the pads' centre).
    pub pad_center_depth_m: f64,
    /// Pre-grasp retreat along -z, metres.
    pub pregrasp_distance_m: f64,
    /// Extra opening at the pre-grasp, metres (capped at `max_aperture_m`).
    pub pregrasp_extra_opening_m: f64,
    /// Poses checked along the retreat (count), evenly spaced, the last at the full pre-grasp distance.
    pub pregrasp_checks: u32,
}

impl GripperModel {
    /// The Franka Panda hand with its standard fingers.
    pub fn panda() -> GripperModel {
        GripperModel {
            max_aperture_m: 0.08,
            aperture_margin_m: 0.005,
            min_width_m: 0.002,
            hand_center_tcp: Vector3::new(0.0, -0.0018, -0.0834),
            hand_half_extents: Vector3::new(0.0316, 0.1022, 0.046),
            finger_length_m: 0.0538,
            finger_tip_beyond_tcp_m: 0.0088,
            finger_width_m: 0.021,
            finger_thickness_m: 0.0264,
            contact_clearance_m: 0.003,
            pad_center_depth_m: 0.0,
            pregrasp_distance_m: 0.10,
            pregrasp_extra_opening_m: 0.01,
            pregrasp_checks: 2,
        }
    }

    /// The widest accepted grasp width.
    pub fn max_width_m(&self) -> f64 {
        self.max_aperture_m - self.aperture_margin_m
    }

    /// The two fingers and the hand (in that order: the small boxes first, as they are the cheaper and the
    /// likelier to collide near the object) for a finger opening `width_m`, in the TCP frame.
    pub fn boxes_in_tcp(&self, width_m: f64) -> [Obb; 3] {
        let reach = self.finger_thickness_m - self.contact_clearance_m;
        let finger_y = 0.5 * width_m + self.contact_clearance_m + 0.5 * reach;
        let finger_half = Vector3::new(
            0.5 * self.finger_width_m,
            0.5 * reach.max(0.0),
            0.5 * self.finger_length_m,
        );
        let finger_z = self.finger_tip_beyond_tcp_m - 0.5 * self.finger_length_m;
        [
            Obb {
                center: Point3::new(0.0, finger_y, finger_z),
                axes: Matrix3::identity(),
                half_extents: finger_half,
            },
            Obb {
                center: Point3::new(0.0, -finger_y, finger_z),
                axes: Matrix3::identity(),
                half_extents: finger_half,
            },
            Obb {
                center: Point3::from(self.hand_center_tcp),
                axes: Matrix3::identity(),
                half_extents: self.hand_half_extents,
            },
        ]
    }

    /// The boxes for the gripper at `frame_from_tcp` with opening `width_m`, in that frame.
    pub fn boxes_at(&self, frame_from_tcp: &Isometry3<f64>, width_m: f64) -> [Obb; 3] {
        self.boxes_in_tcp(width_m)
            .map(|b| b.transformed(frame_from_tcp))
    }

    /// The retreat poses checked for the pre-grasp (`frame_from_tcp` moved back along its -z), with the
    /// pre-grasp opening.
    pub fn pregrasp_poses(
        &self,
        frame_from_tcp: &Isometry3<f64>,
    ) -> impl Iterator<Item = Isometry3<f64>> + '_ {
        let n = self.pregrasp_checks.max(1);
        let pose = *frame_from_tcp;
        let d = self.pregrasp_distance_m;
        (1..=n).map(move |k| pose * Translation3::new(0.0, 0.0, -d * f64::from(k) / f64::from(n)))
    }

    /// The finger opening used at the pre-grasp for a grasp of width `width_m`.
    pub fn pregrasp_width_m(&self, width_m: f64) -> f64 {
        (width_m + self.pregrasp_extra_opening_m)
            .min(self.max_aperture_m)
            .max(width_m)
    }
}

impl Default for GripperModel {
    fn default() -> Self {
        GripperModel::panda()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finger_boxes_sit_outside_the_contacts_and_end_at_the_tcp() {
        let g = GripperModel::panda();
        let [f1, f2, hand] = g.boxes_in_tcp(0.04);
        // Inner faces just outside the contacts at y = +-0.02.
        assert!((f1.center.y - f1.half_extents.y - 0.023).abs() < 1e-12);
        assert!((f2.center.y + f2.half_extents.y + 0.023).abs() < 1e-12);
        // Outer faces at width / 2 + thickness.
        assert!((f1.center.y + f1.half_extents.y - 0.0464).abs() < 1e-12);
        // Tips 8.8 mm past the TCP, bases at -0.045; the hand spans -0.129..-0.037.
        assert!((f1.center.z + f1.half_extents.z - 0.0088).abs() < 1e-12);
        assert!((f1.center.z - f1.half_extents.z + 0.045).abs() < 1e-12);
        assert!((hand.center.z + hand.half_extents.z + 0.0374).abs() < 1e-12);
        assert!((hand.center.z - hand.half_extents.z + 0.1294).abs() < 1e-12);
        let poses: Vec<_> = g.pregrasp_poses(&Isometry3::identity()).collect();
        assert_eq!(poses.len(), 2);
        assert!((poses[1].translation.z + 0.1).abs() < 1e-12);
        assert!((g.pregrasp_width_m(0.075) - 0.08).abs() < 1e-12);
    }
}
