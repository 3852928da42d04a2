//! Grasp filters: the strategy's contact region (object frame), the approach cone (world frame) and the
//! gripper's clearance against scene obstacles (world frame) at the grasp and along the pre-grasp retreat.
//! Tests run cheapest first and a grasp is counted once, under the first test it fails.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3};

use super::bvh::TriangleBvh;
use super::collide::Obb;
use super::cone::ApproachCone;
use super::grasp::Grasp;
use super::gripper::GripperModel;
use super::{RejectReason, SamplingStats};
use crate::geometry::{Aabb, TriMesh};

/// A region of the object's surface, as a predicate over points in the object frame (metres).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ContactRegion {
    /// Everywhere.
    Any,
    /// Inside an axis-aligned box (boundary included).
    Aabb { aabb: Aabb },
    /// Inside an oriented box.
    Box { obb: Obb },
    /// `z_min_m <= z <= z_max_m`.
    HeightBand { z_min_m: f64, z_max_m: f64 },
    /// Distance from the vertical line through `(center_x_m, center_y_m)` in `[r_min_m, r_max_m]`.
    RadialBand {
        center_x_m: f64,
        center_y_m: f64,
        r_min_m: f64,
        r_max_m: f64,
    },
    /// Inside every one of the regions.
    AllOf { regions: Vec<ContactRegion> },
    /// Inside at least one of the regions.
    AnyOf { regions: Vec<ContactRegion> },
    /// Outside the region.
    Not { region: Box<ContactRegion> },
}

impl ContactRegion {
    /// Whether the point (object frame) lies in the region.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        match self {
            ContactRegion::Any => true,
            ContactRegion::Aabb { aabb } => aabb.contains(p),
            ContactRegion::Box { obb } => obb.contains(p),
            ContactRegion::HeightBand { z_min_m, z_max_m } => *z_min_m <= p.z && p.z <= *z_max_m,
            ContactRegion::RadialBand {
                center_x_m,
                center_y_m,
                r_min_m,
                r_max_m,
            } => {
                let r = (p.x - center_x_m).hypot(p.y - center_y_m);
                *r_min_m <= r && r <= *r_max_m
            }
            ContactRegion::AllOf { regions } => regions.iter().all(|r| r.contains(p)),
            ContactRegion::AnyOf { regions } => regions.iter().any(|r| r.contains(p)),
            ContactRegion::Not { region } => !region.contains(p),
        }
    }
}

/// What a grasp strategy asks of the contacts: both must lie in `region`, and the width (if given) in
/// `width_range_m` (metres, inclusive).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactConstraint {
    pub region: ContactRegion,
    pub width_range_m: Option<(f64, f64)>,
}

impl ContactConstraint {
    /// No constraint.
    pub fn any() -> ContactConstraint {
        ContactConstraint {
            region: ContactRegion::Any,
            width_range_m: None,
        }
    }

    /// Both contacts in `region`, any width.
    pub fn within(region: ContactRegion) -> ContactConstraint {
        ContactConstraint {
            region,
            width_range_m: None,
        }
    }

    /// `rim` on an upright cup with bounding box `aabb` (object frame): both contacts within `band_m` of
    /// the top, and the fingers straddling the wall (width at most `max_width_m`, e.g. 1.5x the wall).
    pub fn cup_rim(aabb: &Aabb, band_m: f64, max_width_m: f64) -> ContactConstraint {
        ContactConstraint {
            region: ContactRegion::HeightBand {
                z_min_m: aabb.max.z - band_m,
                z_max_m: aabb.max.z,
            },
            width_range_m: Some((0.0, max_width_m)),
        }
    }

    /// `body` on an upright cup with bounding box `aabb`: both contacts on the outer wall (within
    /// `radial_tolerance_m` of the outer radius) and below the rim band `rim_band_m`, so the fingers
    /// straddle the whole cup.
    pub fn cup_body(aabb: &Aabb, rim_band_m: f64, radial_tolerance_m: f64) -> ContactConstraint {
        let c = aabb.center();
        let e = aabb.extent();
        ContactConstraint {
            region: ContactRegion::AllOf {
                regions: vec![
                    ContactRegion::HeightBand {
                        z_min_m: aabb.min.z,
                        z_max_m: aabb.max.z - rim_band_m,
                    },
                    ContactRegion::RadialBand {
                        center_x_m: c.x,
                        center_y_m: c.y,
                        r_min_m: 0.5 * e.x.min(e.y) - radial_tolerance_m,
                        r_max_m: f64::INFINITY,
                    },
                ],
            },
            width_range_m: None,
        }
    }

    /// `handle`: both contacts inside the handle's box (object frame).
    pub fn handle(handle_box: Obb) -> ContactConstraint {
        ContactConstraint::within(ContactRegion::Box { obb: handle_box })
    }

    /// Whether the grasp's contacts and width satisfy the constraint.
    pub fn admits(&self, grasp: &Grasp) -> bool {
        self.admits_contacts(&grasp.contacts, grasp.width_m)
    }

    /// Whether two contacts (object frame) `width_m` apart satisfy the constraint.
    pub fn admits_contacts(&self, contacts: &[Point3<f64>; 2], width_m: f64) -> bool {
        if let Some((lo, hi)) = self.width_range_m {
            if width_m < lo || width_m > hi {
                return false;
            }
        }
        contacts.iter().all(|p| self.region.contains(p))
    }
}

/// A triangle mesh obstacle placed in the world, with its hierarchy built once.
#[derive(Debug, Clone)]
pub struct MeshObstacle {
    /// Pose of the mesh frame in the world.
    pub world_from_mesh: Isometry3<f64>,
    mesh_from_world: Isometry3<f64>,
    /// Whether the mesh is a closed solid (a box wholly inside it then counts as overlapping).
    solid: bool,
    bvh: Arc<TriangleBvh>,
}

impl MeshObstacle {
    /// Builds the hierarchy over `mesh` (its own frame) placed at `world_from_mesh`. With `solid`, the mesh
    /// must be closed: a box wholly inside it overlaps (decided by ray parity); without, only boxes that
    /// meet the surface do.
    pub fn new(mesh: &TriMesh, world_from_mesh: Isometry3<f64>, solid: bool) -> MeshObstacle {
        MeshObstacle {
            world_from_mesh,
            mesh_from_world: world_from_mesh.inverse(),
            solid,
            bvh: Arc::new(TriangleBvh::new(mesh)),
        }
    }

    /// The same mesh placed at `world_from_mesh` instead (the hierarchy is shared, not rebuilt).
    pub fn placed_at(&self, world_from_mesh: Isometry3<f64>) -> MeshObstacle {
        MeshObstacle {
            world_from_mesh,
            mesh_from_world: world_from_mesh.inverse(),
            solid: self.solid,
            bvh: Arc::clone(&self.bvh),
        }
    }

    /// Whether the world-frame box meets the mesh (its surface, or its inside for a solid).
    pub fn overlaps(&self, obb_world: &Obb) -> bool {
        let local = obb_world.transformed(&self.mesh_from_world);
        if self.bvh.overlaps_obb(&local) {
            return true;
        }
        // Not touching the surface: either wholly inside or wholly outside; test the centre.
        self.solid && self.bvh.contains_point(&local.center)
    }
}

/// A scene obstacle in the world frame.
#[derive(Debug, Clone)]
pub enum Obstacle {
    Box(Obb),
    Mesh(Arc<MeshObstacle>),
}

impl Obstacle {
    /// An axis-aligned box obstacle.
    pub fn aabb(aabb: &Aabb) -> Obstacle {
        Obstacle::Box(Obb::from_aabb(aabb))
    }

    /// Whether the world-frame box meets the obstacle.
    pub fn overlaps(&self, obb_world: &Obb) -> bool {
        match self {
            Obstacle::Box(b) => b.overlaps(obb_world),
            Obstacle::Mesh(m) => m.overlaps(obb_world),
        }
    }
}

/// The filter for one strategy and scene.
#[derive(Debug, Clone)]
pub struct GraspFilter<'a> {
    /// The gripper the grasps were sampled for (its boxes are the ones checked).
    pub gripper: GripperModel,
    /// The strategy's contact constraint (object frame).
    pub contact: ContactConstraint,
    /// The approach cone (world frame); `None` admits every approach.
    pub cone: Option<ApproachCone>,
    /// Scene obstacles (world frame): other entities, the table.
    pub obstacles: &'a [Obstacle],
    /// Gripper boxes are grown by this much before the obstacle tests, metres.
    pub clearance_m: f64,
    /// Whether to check the pre-grasp retreat too.
    pub check_pregrasp: bool,
}

impl<'a> GraspFilter<'a> {
    /// No constraint, no cone, no obstacles, zero clearance, pre-grasp checked.
    pub fn new(gripper: GripperModel) -> GraspFilter<'a> {
        GraspFilter {
            gripper,
            contact: ContactConstraint::any(),
            cone: None,
            obstacles: &[],
            clearance_m: 0.0,
            check_pregrasp: true,
        }
    }

    pub fn with_contact(self, contact: ContactConstraint) -> GraspFilter<'a> {
        GraspFilter { contact, ..self }
    }

    pub fn with_cone(self, cone: ApproachCone) -> GraspFilter<'a> {
        GraspFilter {
            cone: Some(cone),
            ..self
        }
    }

    pub fn with_obstacles(self, obstacles: &'a [Obstacle]) -> GraspFilter<'a> {
        GraspFilter { obstacles, ..self }
    }

    /// The first test the grasp fails for an object at `world_from_object`, or `None` if it passes all.
    pub fn check(&self, grasp: &Grasp, world_from_object: &Isometry3<f64>) -> Option<RejectReason> {
        if !self.contact.admits(grasp) {
            return Some(RejectReason::Region);
        }
        if let Some(cone) = &self.cone {
            if !cone.admits(&grasp.approach_world(world_from_object)) {
                return Some(RejectReason::ApproachCone);
            }
        }
        if self.obstacles.is_empty() {
            return None;
        }
        let world_from_tcp = world_from_object * grasp.object_from_gripper;
        if self.boxes_hit(&world_from_tcp, grasp.width_m) {
            return Some(RejectReason::Collision);
        }
        if self.check_pregrasp {
            let open = self.gripper.pregrasp_width_m(grasp.width_m);
            if self
                .gripper
                .pregrasp_poses(&world_from_tcp)
                .any(|pose| self.boxes_hit(&pose, open))
            {
                return Some(RejectReason::PregraspCollision);
            }
        }
        None
    }

    fn boxes_hit(&self, world_from_tcp: &Isometry3<f64>, width: f64) -> bool {
        self.gripper
            .boxes_at(world_from_tcp, width)
            .iter()
            .map(|b| b.inflated(self.clearance_m))
            .any(|b| self.obstacles.iter().any(|o| o.overlaps(&b)))
    }
}

/// Keeps the grasps (object frame) that pass `filter` for an object at `world_from_object`, in input order.
pub fn filter_grasps(
    grasps: &[Grasp],
    world_from_object: &Isometry3<f64>,
    filter: &GraspFilter<'_>,
) -> (Vec<Grasp>, SamplingStats) {
    let mut stats = SamplingStats::default();
    let mut kept = Vec::new();
    for g in grasps {
        stats.samples += 1;
        match filter.check(g, world_from_object) {
            Some(reason) => stats.reject(reason),
            None => kept.push(*g),
        }
    }
    stats.accepted = kept.len() as u64;
    (kept, stats)
}

/// A table-like slab: the box `[x0, x1] x [y0, y1] x [top - thickness, top]` as an obstacle.
pub fn slab(x: (f64, f64), y: (f64, f64), top_z: f64, thickness: f64) -> Obstacle {
    Obstacle::aabb(&Aabb {
        min: Point3::new(x.0, y.0, top_z - thickness),
        max: Point3::new(x.1, y.1, top_z),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn regions_combine() {
        let band = ContactRegion::HeightBand {
            z_min_m: 0.0,
            z_max_m: 0.1,
        };
        let ring = ContactRegion::RadialBand {
            center_x_m: 0.0,
            center_y_m: 0.0,
            r_min_m: 0.03,
            r_max_m: 0.04,
        };
        let both = ContactRegion::AllOf {
            regions: vec![band.clone(), ring.clone()],
        };
        assert!(both.contains(&Point3::new(0.035, 0.0, 0.05)));
        assert!(!both.contains(&Point3::new(0.01, 0.0, 0.05)));
        assert!(!both.contains(&Point3::new(0.035, 0.0, 0.15)));
        let not = ContactRegion::Not {
            region: Box::new(ring),
        };
        assert!(not.contains(&Point3::new(0.0, 0.0, 0.0)));
        let json = serde_json::to_string(&both).unwrap();
        let back: ContactRegion = serde_json::from_str(&json).unwrap();
        assert_eq!(back, both);
        assert!(json.contains(r#""kind":"all_of""#), "{json}");
    }

    #[test]
    fn mesh_obstacle_is_tested_in_its_own_frame() {
        let mesh = crate::sampling::shapes::closed_box(Vector3::new(0.05, 0.05, 0.05));
        let placed = MeshObstacle::new(&mesh, Isometry3::translation(1.0, 0.0, 0.0), true);
        let surface = MeshObstacle::new(&mesh, Isometry3::translation(1.0, 0.0, 0.0), false);
        let probe = |x: f64| {
            Obb::new(
                &Isometry3::translation(x, 0.0, 0.0),
                Vector3::new(0.01, 0.01, 0.01),
            )
        };
        assert!(placed.overlaps(&probe(1.055)));
        assert!(!placed.overlaps(&probe(1.07)));
        assert!(!placed.overlaps(&probe(0.0)));
        // A small box wholly inside: only the solid reports it.
        assert!(placed.overlaps(&probe(1.0)));
        assert!(!surface.overlaps(&probe(1.0)));
    }
}
