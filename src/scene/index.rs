//! [`SceneIndex`]: the immutable, queryable digital twin of a scene file (loaded by [`super::load`]):
//! entities, their parts, joints and regions, and poses at a layout. Poses are in the world frame W (the
//! robot base, `panda_link0`, z up, table top at z = 0); lengths in metres, angles in radians.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use serde_json::Value;

use super::asset::{Asset, Joint, Part};
use super::background::Background;
use super::error::{QueryError, TreeError};
use super::layout::{Layout, Variation};
use super::region::{Region, RegionKind, Shape};
use crate::geometry::{Aabb, TriMesh};

/// The scene file format tag.
pub const SCENE_FORMAT: &str = "knowdemo.scene/1";

/// Entities whose collision pieces overlap by more than this (metres, on every axis of their world
/// bounding boxes) are in collision. Resting contact (touching faces) stays below it.
pub const OVERLAP_TOLERANCE_M: f64 = 5e-4;

/// An entity of the scene: an asset placed in the world.
#[derive(Debug, Clone)]
pub struct Entity {
    pub id: String,
    /// The asset path as written in the scene file and resolved against the scene file's folder.
    pub asset_path: PathBuf,
    pub asset: Arc<Asset>,
    /// Welded to the world (furniture) rather than a free body.
    pub fixed: bool,
    /// A distractor (not referenced by the task).
    pub distractor: bool,
    /// Member of a presence group (present in some layouts only).
    pub optional: bool,
    /// The pose written in the scene file (world from the asset's root link).
    pub nominal_pose: Isometry3<f64>,
    /// The joint positions written in the scene file (every movable joint; 0 where not written).
    pub nominal_joints: BTreeMap<String, f64>,
    /// The entity's index in the scene file's `entities` array.
    pub file_index: usize,
    /// Physics only: it supports and collides but is not drawn in the images composited over a camera's
    /// background (the photo shows the real one).
    pub physics_only: bool,
}

impl Entity {
    /// The object type (`cup`, `drawer_cabinet`, ...).
    pub fn object_type(&self) -> &str {
        &self.asset.object_type
    }
}

/// The fixed camera: pinhole intrinsics (pixels) and its pose. The camera frame is Drake's: +x right,
/// +y down, +z along the optical axis.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Camera {
    pub name: String,
    /// Image size in pixels.
    pub width: u32,
    pub height: u32,
    /// Focal lengths in pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point in pixels.
    pub cx: f64,
    pub cy: f64,
    /// The camera frame (Drake convention) in the world frame.
    pub world_from_camera: Isometry3<f64>,
    /// The photo of the real workspace taken from this camera, over which renders are composited.
    pub background: Option<Background>,
}

impl Camera {
    /// The vertical field of view (radians).
    pub fn fov_y_rad(&self) -> f64 {
        2.0 * (f64::from(self.height) / (2.0 * self.fy)).atan()
    }

    /// The camera as plain JSON (`world_from_camera` as a row-major 4x4), the format the bridge reads;
    /// with a background, `background` holds its `path` and the photo's `width`, `height`, `fx`, `fy`,
    /// `cx`, `cy` (a camera without one has no such key).
    pub fn to_json(&self) -> Value {
        let mut v = serde_json::json!({
            "name": self.name, "width": self.width, "height": self.height,
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "world_from_camera": super::layout::matrix_row_major(&self.world_from_camera),
        });
        if let Some(b) = &self.background {
            v["background"] = serde_json::json!({
                "path": b.path.to_string_lossy(), "width": b.width, "height": b.height,
                "fx": b.fx, "fy": b.fy, "cx": b.cx, "cy": b.cy,
            });
        }
        v
    }
}

/// The camera pose that looks from `eye` at `target` with `up` roughly up (Drake camera convention).
/// `None` when the view direction is zero or parallel to `up`.
pub fn look_at(eye: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Option<Isometry3<f64>> {
    let z = (target - eye).try_normalize(1e-9)?;
    let x = z.cross(&up).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

/// The robot the scene is built around (prepared by scripts/setup; not parsed by the index).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RobotSpec {
    /// The URDF path resolved against the scene file's folder.
    pub urdf: PathBuf,
    /// The base link, welded at the world origin.
    pub base_link: String,
    /// The home configuration of the arm joints (radians, inside the Panda's limits).
    pub home: [f64; crate::robot::ARM_DOF],
    /// The finger opening at home (metres, each finger).
    pub fingers: f64,
}

/// A part of an entity, as queries return it.
#[derive(Debug, Clone, Copy)]
pub struct PartRef<'a> {
    pub entity: &'a Entity,
    pub part: &'a Part,
}

impl<'a> PartRef<'a> {
    /// The part's region, if it has one.
    pub fn region(&self) -> Option<&'a Region> {
        self.part.region.as_ref()
    }

    /// The joint that moves the part (`None` for parts of a rigid asset or of the root link).
    pub fn joint(&self) -> Option<&'a Joint> {
        self.entity.asset.moving_joint(&self.part.link)
    }

    /// `entity/part`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.entity.id, self.part.name)
    }
}

/// A part's region placed in the world at one layout: what grounding and samplers work with.
#[derive(Debug, Clone, Copy)]
pub struct WorldRegion<'a> {
    pub part: PartRef<'a>,
    pub kind: RegionKind,
    pub shape: Shape,
    /// The region frame in the world at the layout.
    pub world_from_region: Isometry3<f64>,
    /// A handle's axis in the world frame.
    pub axis: Option<Unit<Vector3<f64>>>,
    /// The outward normal in the world frame (planar shapes: the region frame's +z unless given).
    pub normal: Option<Unit<Vector3<f64>>>,
}

impl WorldRegion<'_> {
    /// Whether a world point is a member (see [`Shape::contains`]; `tolerance` in metres).
    pub fn contains(&self, world_point: &Point3<f64>, tolerance: f64) -> bool {
        self.shape.contains(
            &self.world_from_region.inverse_transform_point(world_point),
            tolerance,
        )
    }

    /// The region's bounding box in the world frame.
    pub fn aabb(&self) -> Aabb {
        self.shape.aabb().transformed(&self.world_from_region)
    }

    /// The world point at the centre of the region's bounding box in its own frame (the centre of a box,
    /// rectangle, disc, annulus or sphere; the mid-height point on the axis of a cylinder).
    pub fn center(&self) -> Point3<f64> {
        self.world_from_region * self.shape.aabb().center()
    }

    /// A point given in the region frame, in the world frame.
    pub fn to_world(&self, region_point: &Point3<f64>) -> Point3<f64> {
        self.world_from_region * region_point
    }
}

/// The digital-twin index of one scene file. Immutable: per-layout state lives in [`Layout`].
#[derive(Debug, Clone)]
pub struct SceneIndex {
    /// The scene file the index was loaded from.
    pub file: PathBuf,
    /// The task folder name.
    pub task: String,
    pub description: String,
    pub(super) entities: Vec<Entity>,
    /// The fixed task camera.
    pub camera: Camera,
    /// The robot the scene is built around, when the file names one.
    pub robot: Option<RobotSpec>,
    /// How layouts vary (poses, joint states, presence).
    pub variation: Variation,
    pub(super) nominal: Layout,
}

impl SceneIndex {
    /// Replaces the camera's background with the photo at `path` (a run's `--background`), checked as the
    /// scene file's `camera.background` is: the error names the file and what is wrong with it.
    pub fn set_background(&mut self, path: &std::path::Path) -> Result<(), String> {
        self.camera.background = Some(Background::for_camera(path, &self.camera)?);
        Ok(())
    }

    /// The arm's configuration at the start of every attempt: the `robot` block's `home`, or the Panda's
    /// documented home ([`crate::robot::HOME`]) when the scene has no robot block.
    pub fn home(&self) -> [f64; crate::robot::ARM_DOF] {
        self.robot.as_ref().map_or(crate::robot::HOME, |r| r.home)
    }

    // ----- entities and parts ------------------------------------------------------------------------

    /// Entities in scene-file order.
    pub fn entities(&self) -> &[Entity] {
        &self.entities
    }

    /// The entity with this id.
    pub fn entity(&self, id: &str) -> Option<&Entity> {
        self.entities.iter().find(|e| e.id == id)
    }

    pub(super) fn entity_or_err(&self, id: &str) -> Result<&Entity, QueryError> {
        self.entity(id)
            .ok_or_else(|| QueryError::UnknownEntity { entity: id.into() })
    }

    /// Entities of an object type (`cup`, `plate`, ...), in file order.
    pub fn entities_of_type(&self, object_type: &str) -> Vec<&Entity> {
        self.entities
            .iter()
            .filter(|e| e.object_type() == object_type)
            .collect()
    }

    /// Entities for which `pred` holds (for queries by property: fixed, distractor, optional, ...).
    pub fn entities_where(&self, pred: impl Fn(&Entity) -> bool) -> Vec<&Entity> {
        self.entities.iter().filter(|e| pred(e)).collect()
    }

    /// A part of an entity.
    pub fn part(&self, entity: &str, part: &str) -> Result<PartRef<'_>, QueryError> {
        let e = self.entity_or_err(entity)?;
        let p = e
            .asset
            .parts
            .get(part)
            .ok_or_else(|| QueryError::UnknownPart {
                entity: entity.into(),
                part: part.into(),
                known: e.asset.parts.keys().cloned().collect::<Vec<_>>().join(", "),
            })?;
        Ok(PartRef { entity: e, part: p })
    }

    /// Every part of an entity (sorted by name).
    pub fn parts(&self, entity: &str) -> Result<Vec<PartRef<'_>>, QueryError> {
        let e = self.entity_or_err(entity)?;
        Ok(e.asset
            .parts
            .values()
            .map(|p| PartRef { entity: e, part: p })
            .collect())
    }

    /// The named part of every entity of a type (`("drawer_cabinet", "handle")`), in file order.
    pub fn find_parts(&self, object_type: &str, part: &str) -> Vec<PartRef<'_>> {
        self.entities
            .iter()
            .filter(|e| e.object_type() == object_type)
            .filter_map(|e| {
                e.asset
                    .parts
                    .get(part)
                    .map(|p| PartRef { entity: e, part: p })
            })
            .collect()
    }

    /// Every part with a region of this kind, in file order then part name.
    pub fn regions(&self, kind: RegionKind) -> Vec<PartRef<'_>> {
        self.entities
            .iter()
            .flat_map(|e| {
                e.asset
                    .parts
                    .values()
                    .map(move |p| PartRef { entity: e, part: p })
            })
            .filter(|r| r.region().is_some_and(|g| g.kind == kind))
            .collect()
    }

    /// The joint that moves a part (`Ok(None)` for a part that does not move relative to its entity).
    pub fn joint_of_part(&self, entity: &str, part: &str) -> Result<Option<&Joint>, QueryError> {
        Ok(self.part(entity, part)?.joint())
    }

    // ----- poses -------------------------------------------------------------------------------------

    /// The layout written in the scene file: nominal poses and joint positions, every entity present.
    pub fn nominal_layout(&self) -> &Layout {
        &self.nominal
    }

    /// World from an entity's link at the layout's joint positions.
    pub fn world_from_link(
        &self,
        layout: &Layout,
        entity: &str,
        link: &str,
    ) -> Result<Isometry3<f64>, QueryError> {
        let e = self.entity_or_err(entity)?;
        let world_from_entity =
            layout
                .world_from_entity
                .get(entity)
                .ok_or_else(|| QueryError::NotPresent {
                    entity: entity.into(),
                })?;
        let empty = BTreeMap::new();
        let q = layout.joint_positions.get(entity).unwrap_or(&empty);
        if !e.asset.links.contains_key(link) {
            return Err(QueryError::UnknownLink {
                entity: entity.into(),
                link: link.into(),
            });
        }
        let root_from_link = e
            .asset
            .root_from_link(link, q)
            .map_err(|source| match source {
                TreeError::MissingJoint { joint } => QueryError::MissingJoint {
                    entity: entity.into(),
                    joint,
                },
                source => QueryError::Tree {
                    entity: entity.into(),
                    source,
                },
            })?;
        Ok(world_from_entity * root_from_link)
    }

    /// World from a part: the link frame composed with the region frame (the link frame for a part
    /// without a region).
    pub fn world_from_part(
        &self,
        layout: &Layout,
        entity: &str,
        part: &str,
    ) -> Result<Isometry3<f64>, QueryError> {
        let p = self.part(entity, part)?;
        let world_from_link = self.world_from_link(layout, entity, &p.part.link)?;
        Ok(match p.region() {
            Some(r) => world_from_link * r.link_from_region,
            None => world_from_link,
        })
    }

    /// The part's collision pieces as triangle meshes in the world frame.
    pub fn part_collision_meshes(
        &self,
        layout: &Layout,
        entity: &str,
        part: &str,
    ) -> Result<Vec<TriMesh>, QueryError> {
        let p = self.part(entity, part)?;
        let world_from_link = self.world_from_link(layout, entity, &p.part.link)?;
        let Some(link) = p.entity.asset.links.get(&p.part.link) else {
            return Err(QueryError::UnknownLink {
                entity: entity.into(),
                link: p.part.link.clone(),
            });
        };
        Ok(p.part
            .collisions
            .iter()
            .filter_map(|k| link.collisions.get(*k))
            .map(|c| c.mesh.transformed(&world_from_link))
            .collect())
    }

    /// Every collision piece of an entity in the world frame, labelled `link/collision`.
    pub fn entity_collision_meshes(
        &self,
        layout: &Layout,
        entity: &str,
    ) -> Result<Vec<(String, TriMesh)>, QueryError> {
        let e = self.entity_or_err(entity)?;
        let mut out = Vec::new();
        for (name, link) in &e.asset.links {
            let world_from_link = self.world_from_link(layout, entity, name)?;
            for c in &link.collisions {
                out.push((
                    format!("{name}/{}", c.name),
                    c.mesh.transformed(&world_from_link),
                ));
            }
        }
        Ok(out)
    }

    /// The centre of an entity's collision pieces measured in their links' own frames: the centre of the
    /// world box around each link's link-frame bounding box, placed at the layout. A turned object keeps
    /// the centre it has unturned (the world axis-aligned box of its turned mesh would not). `None` for an
    /// entity without collision pieces.
    pub fn entity_center(
        &self,
        layout: &Layout,
        entity: &str,
    ) -> Result<Option<Point3<f64>>, QueryError> {
        let e = self.entity_or_err(entity)?;
        let mut corners = Vec::new();
        for (name, link) in &e.asset.links {
            let mut local: Option<Aabb> = None;
            for b in link.collisions.iter().filter_map(|c| c.mesh.aabb()) {
                local = Some(match local {
                    Some(a) => Aabb {
                        min: a.min.inf(&b.min),
                        max: a.max.sup(&b.max),
                    },
                    None => b,
                });
            }
            let Some(local) = local else { continue };
            let world_from_link = self.world_from_link(layout, entity, name)?;
            let placed = local.transformed(&world_from_link);
            corners.extend([placed.min, placed.max]);
        }
        Ok(Aabb::from_points(&corners).map(|b| b.center()))
    }

    /// A part's region in the world at the layout (kind, shape, pose, world axis and normal).
    pub fn world_region(
        &self,
        layout: &Layout,
        entity: &str,
        part: &str,
    ) -> Result<WorldRegion<'_>, QueryError> {
        let p = self.part(entity, part)?;
        let region = p.region().ok_or_else(|| QueryError::NoRegion {
            entity: entity.into(),
            part: part.into(),
        })?;
        let world_from_region = self.world_from_part(layout, entity, part)?;
        Ok(WorldRegion {
            part: p,
            kind: region.kind,
            shape: region.shape,
            world_from_region,
            axis: region.axis.map(|a| world_from_region.rotation * a),
            normal: region
                .normal_local()
                .map(|n| world_from_region.rotation * n),
        })
    }

    /// Whether a world point is a member of a part's region at the layout (see
    /// [`crate::scene::Shape::contains`]; `tolerance` in metres).
    pub fn region_contains(
        &self,
        layout: &Layout,
        entity: &str,
        part: &str,
        world_point: &Point3<f64>,
        tolerance: f64,
    ) -> Result<bool, QueryError> {
        let p = self.part(entity, part)?;
        let region = p.region().ok_or_else(|| QueryError::NoRegion {
            entity: entity.into(),
            part: part.into(),
        })?;
        let world_from_region = self.world_from_part(layout, entity, part)?;
        Ok(region.contains_local(
            &world_from_region.inverse_transform_point(world_point),
            tolerance,
        ))
    }

    /// Whether a world point lies inside a containment volume (drawer interior, microwave interior, cup cavity).
    pub fn point_in_volume(
        &self,
        layout: &Layout,
        entity: &str,
        part: &str,
        world_point: &Point3<f64>,
    ) -> Result<bool, QueryError> {
        let p = self.part(entity, part)?;
        let kind = p.region().map(|r| r.kind);
        if kind != Some(RegionKind::ContainmentVolume) {
            return Err(QueryError::NotAVolume {
                entity: entity.into(),
                part: part.into(),
                kind: kind
                    .map(|k| k.as_str())
                    .unwrap_or("part without a region")
                    .into(),
            });
        }
        self.region_contains(layout, entity, part, world_point, 0.0)
    }

    /// Region membership: every present part whose region holds the world point (within `tolerance`).
    pub fn regions_containing(
        &self,
        layout: &Layout,
        world_point: &Point3<f64>,
        tolerance: f64,
    ) -> Vec<PartRef<'_>> {
        self.entities
            .iter()
            .filter(|e| layout.is_present(&e.id))
            .flat_map(|e| {
                e.asset
                    .parts
                    .values()
                    .map(move |p| PartRef { entity: e, part: p })
            })
            .filter(|r| {
                r.region().is_some()
                    && self
                        .region_contains(layout, &r.entity.id, &r.part.name, world_point, tolerance)
                        .unwrap_or(false)
            })
            .collect()
    }

    /// The height (metres, along the region normal) of a world point above a support region, when its
    /// projection lies inside the region's outline; `Ok(None)` when it lies outside.
    pub fn height_above_support(
        &self,
        layout: &Layout,
        entity: &str,
        part: &str,
        world_point: &Point3<f64>,
    ) -> Result<Option<f64>, QueryError> {
        let p = self.part(entity, part)?;
        let region = p.region().ok_or_else(|| QueryError::NoRegion {
            entity: entity.into(),
            part: part.into(),
        })?;
        let local = self
            .world_from_part(layout, entity, part)?
            .inverse_transform_point(world_point);
        Ok(match region.shape.footprint_contains(&local) {
            Some(true) => Some(local.z),
            _ => None,
        })
    }
}
