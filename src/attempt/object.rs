//! The carried objects' grasp geometry: each transported entity's mesh (object frame = its root link
//! frame), an antipodal sampler over it and its collision boxes, and the contact constraint of a grasp
//! strategy on one of its parts.

use std::collections::BTreeMap;
use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};

use crate::geometry::{Aabb, TriMesh};
use crate::knowledge::{ActionType, Knowledge};
use crate::resolve::Grounding;
use crate::sampling::{
    AntipodalParams, AntipodalSampler, ContactConstraint, ContactRegion, GripperModel,
    MeshObstacle, Obb, Obstacle,
};
use crate::scene::{SceneIndex, Shape};

/// The object's grasp geometry: its mesh in the object frame and a sampler over it.
pub(super) struct ObjectModel {
    pub sampler: AntipodalSampler,
    pub mesh: TriMesh,
    /// The boxes of the object's collision pieces (object frame), for exact-ish placement overlap tests.
    boxes: Vec<Aabb>,
    /// The object's collision pieces as solid mesh obstacles in the object frame (placed by
    /// [`ObjectModel::obstacles_at`]).
    pieces: Vec<MeshObstacle>,
}

impl ObjectModel {
    /// Whether the object at `world_from_object` meets any obstacle.
    pub fn overlaps(&self, world_from_object: &Isometry3<f64>, obstacles: &[Obstacle]) -> bool {
        self.boxes.iter().any(|b| {
            let body = Obb::from_aabb(b).transformed(world_from_object);
            obstacles.iter().any(|o| o.overlaps(&body))
        })
    }

    /// The object's collision pieces at `world_from_object`, as the obstacles it is to the steps after
    /// it comes to rest there (the world geometry of that layout holds the same meshes).
    pub fn obstacles_at(&self, world_from_object: &Isometry3<f64>) -> Vec<Obstacle> {
        self.pieces
            .iter()
            .map(|m| Obstacle::Mesh(Arc::new(m.placed_at(*world_from_object))))
            .collect()
    }
}

/// The models of the entities bound to the transports' acted-on roles (those with a usable mesh).
pub(super) fn object_models(
    knowledge: &Knowledge,
    index: &SceneIndex,
    grounding: &Grounding,
    gripper: GripperModel,
) -> BTreeMap<String, ObjectModel> {
    let mut models = BTreeMap::new();
    for s in &knowledge.subtasks {
        if s.action.action != ActionType::Transport {
            continue;
        }
        let Some(rg) = grounding.role(&s.id, &s.action.object) else {
            continue;
        };
        let e = rg.binding.entity.clone();
        if models.contains_key(&e) {
            continue;
        }
        if let Some(mesh) = object_mesh(index, &e) {
            if let Ok(sampler) = AntipodalSampler::new(&mesh, gripper, AntipodalParams::default()) {
                let boxes = piece_boxes(index, &e, &mesh);
                let pieces = piece_meshes(index, &e);
                models.insert(
                    e,
                    ObjectModel {
                        sampler,
                        mesh,
                        boxes,
                        pieces,
                    },
                );
            }
        }
    }
    models
}

fn piece_boxes(index: &SceneIndex, entity: &str, mesh: &TriMesh) -> Vec<Aabb> {
    let boxes: Vec<Aabb> = index
        .entity(entity)
        .and_then(|e| e.asset.links.get(&e.asset.root_link))
        .map(|l| l.collisions.iter().filter_map(|c| c.mesh.aabb()).collect())
        .unwrap_or_default();
    if boxes.is_empty() {
        mesh.aabb().into_iter().collect()
    } else {
        boxes
    }
}

/// The collision pieces of the entity's root link (its frame), as solid mesh obstacles.
fn piece_meshes(index: &SceneIndex, entity: &str) -> Vec<MeshObstacle> {
    index
        .entity(entity)
        .and_then(|e| e.asset.links.get(&e.asset.root_link))
        .map(|l| {
            l.collisions
                .iter()
                .filter(|c| c.mesh.aabb().is_some())
                .map(|c| MeshObstacle::new(&c.mesh, Isometry3::identity(), true))
                .collect()
        })
        .unwrap_or_default()
}

/// The object's mesh in its root link frame: the link's visual meshes as the URDF places and scales them,
/// else its collision pieces.
fn object_mesh(index: &SceneIndex, entity: &str) -> Option<TriMesh> {
    let e = index.entity(entity)?;
    let link = e.asset.links.get(&e.asset.root_link)?;
    link.visual_mesh().or_else(|| link.collision_mesh())
}

/// The contact constraint of a grasp strategy on a part's region (object frame = the root link frame).
pub(super) fn contact_constraint(
    index: &SceneIndex,
    entity: &str,
    part: &str,
) -> ContactConstraint {
    let Ok(pref) = index.part(entity, part) else {
        return ContactConstraint::any();
    };
    let Some(region) = pref.region() else {
        return ContactConstraint::any();
    };
    let c = region.link_from_region.translation.vector;
    let has_rim = index.part(entity, "rim").is_ok();
    match region.shape {
        Shape::Annulus {
            inner_radius,
            outer_radius,
        } => {
            let wall = outer_radius - inner_radius;
            ContactConstraint {
                region: ContactRegion::AllOf {
                    regions: vec![
                        ContactRegion::HeightBand {
                            z_min_m: c.z - 0.015,
                            z_max_m: c.z + 0.001,
                        },
                        ContactRegion::RadialBand {
                            center_x_m: c.x,
                            center_y_m: c.y,
                            r_min_m: inner_radius - 0.003,
                            r_max_m: outer_radius + 0.003,
                        },
                    ],
                },
                width_range_m: Some((0.0, 2.0 * wall + 0.004)),
            }
        }
        Shape::CylinderSide { radius, height } => {
            let band = if has_rim { 0.015 } else { 0.0 };
            ContactConstraint::within(ContactRegion::AllOf {
                regions: vec![
                    ContactRegion::HeightBand {
                        z_min_m: c.z - 0.001,
                        z_max_m: c.z + height - band,
                    },
                    ContactRegion::RadialBand {
                        center_x_m: c.x,
                        center_y_m: c.y,
                        r_min_m: radius - 0.004,
                        r_max_m: f64::INFINITY,
                    },
                ],
            })
        }
        Shape::Box { size } => ContactConstraint::within(ContactRegion::Box {
            obb: Obb::new(&region.link_from_region, size * 0.5).inflated(0.005),
        }),
        Shape::Sphere { .. } | Shape::Cylinder { .. } => {
            ContactConstraint::within(ContactRegion::Aabb {
                aabb: {
                    let mut b = region.link_aabb();
                    b.min -= Vector3::repeat(0.005);
                    b.max += Vector3::repeat(0.005);
                    b
                },
            })
        }
        Shape::Rectangle { .. } | Shape::Disc { .. } => ContactConstraint::any(),
    }
}
