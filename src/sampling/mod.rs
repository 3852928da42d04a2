//! Geometric sampling: antipodal grasps on object meshes, approach cones, placements.
//!
//! Pure Rust, deterministic: every sampler takes a `&mut ChaCha8Rng` and gives the same output for the same
//! seed. Lengths in metres, angles in radians. Frames: `O` the object's mesh frame, `W` the world (= robot
//! base, z up), `TCP` the gripper's `panda_hand_tcp` frame (z = approach direction from the gripper towards
//! the object, y = closing direction, origin between the finger pads).
//!
//! - [`cone`]: [`ApproachCone`] (paper eq. 1: a grasp is admitted when `u(g)^T d >= cos(alpha)`) and the
//!   named [`ApproachRule`]s `top_down`, `side`, `part_frame`, `surface_normal`.
//! - [`antipodal`]: [`AntipodalSampler::new`]`(&TriMesh, GripperModel, AntipodalParams)` builds a triangle
//!   BVH once; [`AntipodalSampler::sample`]`(&mut rng, n)` draws `n` area-weighted surface points, casts a
//!   ray into the material (within a small cone about the inward normal) to find each opposing contact,
//!   keeps pairs within the aperture whose normals lie in the friction cone of the grasp axis, and turns
//!   each pair into `rotations` gripper poses about the axis ([`Grasp::object_from_gripper`], TCP
//!   convention); poses whose hand or fingers would cut the object itself are dropped.
//!   [`AntipodalSampler::sample_filtered`]`(&mut rng, n, &world_from_object, &GraspFilter)` pushes a filter
//!   into the sampler: pairs outside the contact region are dropped before poses are built, and the
//!   rotations of a pair are spread over the arc whose approaches lie in the cone (many more kept grasps
//!   per surface sample than `sample` + `filter_grasps`, every one passing the filter).
//! - [`filter`]: [`filter_grasps`]`(grasps, &world_from_object, &GraspFilter)` keeps grasps whose contacts
//!   lie in the strategy's [`ContactConstraint`] (`rim`, `body`, `handle` presets), whose approach lies in
//!   the [`ApproachCone`] (world frame), and whose gripper boxes, at the grasp and along the pre-grasp
//!   retreat, clear the scene [`Obstacle`]s (oriented boxes, triangle meshes).
//! - [`placement`]: [`PlacementSampler`] samples `world_from_object` poses whose footprint lies inside a
//!   destination rectangle (with a margin), resting on its support surface, upright with a free or bounded
//!   yaw, clear of obstacle boxes.
//! - [`grasp`]: the [`Grasp`] value both produce and test.
//! - [`collide`]: [`Obb`] with exact box-box and box-triangle tests; [`bvh`]: the triangle hierarchy;
//!   [`shapes`]: procedural box and cup meshes for tests and benchmarks.
//!
//! Every rejection is counted by reason in a [`SamplingStats`] (a `BTreeMap`, so output order is stable).

pub mod antipodal;
pub mod bvh;
pub mod collide;
pub mod cone;
pub mod filter;
pub mod grasp;
pub mod gripper;
pub mod placement;
pub mod shapes;

use std::collections::BTreeMap;

pub use antipodal::{AntipodalParams, AntipodalSampler, SamplerError};
pub use collide::Obb;
pub use cone::{ApproachCone, ApproachRule, ConeError};
pub use filter::{
    filter_grasps, ContactConstraint, ContactRegion, GraspFilter, MeshObstacle, Obstacle,
};
pub use grasp::Grasp;
pub use gripper::GripperModel;
pub use placement::{
    place_in_order, sample_jointly, Footprint, OrientationRule, Placement, PlacementError,
    PlacementRegion, PlacementSampler, YawRule,
};

/// Why a sample was rejected. Serialised in snake_case (`no_opposing_contact`, ...).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    /// The ray into the material never left the mesh (open or inconsistent mesh).
    NoOpposingContact,
    /// Every opposing contact was farther apart than the usable aperture (or closer than the minimum width).
    Aperture,
    /// A contact normal lies outside the friction cone of the grasp axis.
    FrictionCone,
    /// The gripper boxes cut the grasped object itself (at the grasp or along the pre-grasp retreat).
    ObjectCollision,
    /// A contact lies outside the strategy's contact region (or the width is outside its range).
    Region,
    /// The approach direction lies outside the approach cone.
    ApproachCone,
    /// The gripper boxes at the grasp pose meet a scene obstacle.
    Collision,
    /// The gripper boxes along the pre-grasp retreat meet a scene obstacle.
    PregraspCollision,
    /// A placed footprint crosses the destination boundary (less its margin).
    OutsideRegion,
    /// A placed object overlaps an obstacle.
    Overlap,
    /// A placed object would stick out above the destination's height limit.
    TooTall,
}

impl RejectReason {
    /// The snake_case key counted in reports (`no_opposing_contact`, ...).
    pub fn key(self) -> &'static str {
        match self {
            RejectReason::NoOpposingContact => "no_opposing_contact",
            RejectReason::Aperture => "aperture",
            RejectReason::FrictionCone => "friction_cone",
            RejectReason::ObjectCollision => "object_collision",
            RejectReason::Region => "region",
            RejectReason::ApproachCone => "approach_cone",
            RejectReason::Collision => "collision",
            RejectReason::PregraspCollision => "pregrasp_collision",
            RejectReason::OutsideRegion => "outside_region",
            RejectReason::Overlap => "overlap",
            RejectReason::TooTall => "too_tall",
        }
    }
}

/// Counts from one sampling or filtering pass.
///
/// `samples` counts the draws the pass made (surface points x directions for the grasp sampler, grasps
/// examined for a filter, attempts for the placement sampler); `accepted` what it returned; `rejected`
/// each rejection once, under the first test it failed. The grasp sampler counts `no_opposing_contact`
/// and `aperture` per ray, `friction_cone` per contact pair and `object_collision` per pose, so its counts
/// need not sum to `samples`.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SamplingStats {
    pub samples: u64,
    pub accepted: u64,
    pub rejected: BTreeMap<RejectReason, u64>,
}

impl SamplingStats {
    /// Counts one rejection.
    pub fn reject(&mut self, reason: RejectReason) {
        *self.rejected.entry(reason).or_default() += 1;
    }

    /// The count for one reason (0 if none).
    pub fn rejected_for(&self, reason: RejectReason) -> u64 {
        self.rejected.get(&reason).copied().unwrap_or(0)
    }

    /// Adds another pass's counts to these.
    pub fn merge(&mut self, other: &SamplingStats) {
        self.samples += other.samples;
        self.accepted += other.accepted;
        for (reason, n) in &other.rejected {
            *self.rejected.entry(*reason).or_default() += n;
        }
    }
}

impl std::fmt::Display for SamplingStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "samples {} accepted {}", self.samples, self.accepted)?;
        for (reason, n) in &self.rejected {
            write!(f, " {} {}", reason.key(), n)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_merge_and_serialise_with_reason_names() {
        let mut a = SamplingStats {
            samples: 3,
            ..SamplingStats::default()
        };
        a.reject(RejectReason::Aperture);
        a.reject(RejectReason::NoOpposingContact);
        let mut b = SamplingStats {
            samples: 2,
            accepted: 1,
            ..SamplingStats::default()
        };
        b.reject(RejectReason::Aperture);
        a.merge(&b);
        assert_eq!(a.rejected_for(RejectReason::Aperture), 2);
        assert_eq!(a.rejected_for(RejectReason::Collision), 0);
        let json = serde_json::to_string(&a).unwrap();
        assert_eq!(
            json,
            r#"{"samples":5,"accepted":1,"rejected":{"no_opposing_contact":1,"aperture":2}}"#
        );
        assert_eq!(
            a.to_string(),
            "samples 5 accepted 1 no_opposing_contact 1 aperture 2"
        );
        let back: SamplingStats = serde_json::from_str(&json).unwrap();
        assert_eq!(back, a);
    }
}
