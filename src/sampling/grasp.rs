//! The grasp value: a TCP pose in the object's frame with its two contacts, their normals, the width and
//! the antipodal quality (what the sampler produces and the filters test).

use nalgebra::{Isometry3, Point3, Unit, Vector3};

/// One grasp candidate, in the object's frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Grasp {
    /// The TCP pose in the object frame.
    pub object_from_gripper: Isometry3<f64>,
    /// The sampled contact `p1` and the opposing contact `p2`.
    pub contacts: [Point3<f64>; 2],
    /// Unit outward surface normals at the two contacts.
    pub normals: [Unit<Vector3<f64>>; 2],
    /// Distance between the contacts, metres.
    pub width_m: f64,
    /// Unit approach direction (the TCP z axis), object frame.
    pub approach: Unit<Vector3<f64>>,
    /// Unit closing axis from `p1` to `p2` (the TCP y axis), object frame.
    pub axis: Unit<Vector3<f64>>,
    /// Antipodal alignment: the smaller cosine between the axis and either inward normal, in
    /// `(cos(atan(mu)), 1]`; 1 is perfectly opposed.
    pub quality: f64,
}

impl Grasp {
    /// The approach direction in the world, for an object at `world_from_object`.
    pub fn approach_world(&self, world_from_object: &Isometry3<f64>) -> Vector3<f64> {
        world_from_object.rotation * self.approach.into_inner()
    }
}
