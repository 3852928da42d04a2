//! The scene file (`models/tasks/<task>/scene.json`, format in docs/scene-format.md) and [`SceneIndex`]:
//! the immutable, queryable digital twin built from it. Poses are in the world frame W (the robot base,
//! `panda_link0`, z up, table top at z = 0); lengths in metres, angles in radians.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use super::asset::{Asset, Joint, Part};
use super::error::{Issue, LayoutError, QueryError, SceneError};
use super::json;
use super::layout::{offset_pose, Layout, PoseVariation, PresenceGroup, Variation};
use super::region::{Region, RegionKind, Shape};
use crate::geometry::{Aabb, TriMesh};

/// The scene file format tag.
pub const SCENE_FORMAT: &str = "knowdemo.scene/1";

/// Entities whose collision pieces overlap by more than this (metres, on every axis of their world
/// bounding boxes) are in collision. Resting contact (touching faces) stays below it.
pub const OVERLAP_TOLERANCE_M: f64 = 5e-4;

/// Default rejection-sampling attempts for a layout.
pub const DEFAULT_MAX_ATTEMPTS: usize = 200;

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
}

impl Camera {
    /// The vertical field of view (radians).
    pub fn fov_y_rad(&self) -> f64 {
        2.0 * (f64::from(self.height) / (2.0 * self.fy)).atan()
    }

    /// The camera as plain JSON (`world_from_camera` as a row-major 4x4), the format the bridge reads.
    pub fn to_json(&self) -> Value {
        serde_json::json!({
            "name": self.name, "width": self.width, "height": self.height,
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "world_from_camera": super::layout::matrix_row_major(&self.world_from_camera),
        })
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
    /// The home configuration of the arm joints (radians).
    pub home: Vec<f64>,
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
    entities: Vec<Entity>,
    /// The fixed task camera.
    pub camera: Camera,
    /// The robot the scene is built around, when the file names one.
    pub robot: Option<RobotSpec>,
    /// How layouts vary (poses, joint states, presence).
    pub variation: Variation,
    nominal: Layout,
}

/// A convex collision piece in the world frame, for overlap tests.
struct Piece {
    name: String,
    vertices: Vec<Point3<f64>>,
    aabb: Aabb,
    centroid: Point3<f64>,
}

impl Piece {
    fn new(name: String, vertices: Vec<Point3<f64>>) -> Option<Piece> {
        let aabb = Aabb::from_points(&vertices)?;
        let sum: Vector3<f64> = vertices.iter().map(|p| p.coords).sum();
        let centroid = Point3::from(sum / vertices.len() as f64);
        Some(Piece {
            name,
            vertices,
            aabb,
            centroid,
        })
    }

    fn extent_along(&self, axis: &Vector3<f64>) -> (f64, f64) {
        self.vertices
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let d = p.coords.dot(axis);
                (lo.min(d), hi.max(d))
            })
    }

    /// Whether the pieces' hulls overlap by more than `tolerance` along every candidate axis.
    fn overlaps(&self, other: &Piece, tolerance: f64) -> bool {
        if !self.aabb.overlaps(&other.aabb, tolerance) {
            return false;
        }
        let between = other.centroid - self.centroid;
        let mut axes: Vec<Vector3<f64>> = Vec::with_capacity(18);
        axes.extend(between.try_normalize(1e-12));
        axes.extend(Vector3::new(between.x, between.y, 0.0).try_normalize(1e-12));
        for k in 0..16 {
            let a = std::f64::consts::PI * f64::from(k) / 16.0;
            axes.push(Vector3::new(a.cos(), a.sin(), 0.0));
        }
        axes.iter().all(|axis| {
            let (a0, a1) = self.extent_along(axis);
            let (b0, b1) = other.extent_along(axis);
            a0 + tolerance < b1 && b0 + tolerance < a1
        })
    }
}

fn resolve(dir: &Path, p: &str) -> PathBuf {
    let path = Path::new(p);
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        dir.join(path)
    }
}

fn count_range(v: &Value, path: &str, issues: &mut Vec<Issue>) -> Option<(usize, usize)> {
    let (lo, hi) = json::range(v, path, issues)?;
    if lo < 0.0 || lo.fract() != 0.0 || hi.fract() != 0.0 {
        issues.push(Issue::new(
            path,
            "counts must be non-negative whole numbers",
        ));
        return None;
    }
    Some((lo as usize, hi as usize))
}

fn parse_camera(v: &Value, path: &str, issues: &mut Vec<Issue>) -> Option<Camera> {
    let name = v
        .get("name")
        .and_then(Value::as_str)
        .unwrap_or("task_camera")
        .to_string();
    let intr_path = json::key(path, "intrinsics");
    let intr = json::field(v, path, "intrinsics", issues)?;
    let num = |k: &str, issues: &mut Vec<Issue>| {
        json::field(intr, &intr_path, k, issues)
            .and_then(|x| json::number(x, &json::key(&intr_path, k), issues))
    };
    let width = num("width", issues);
    let height = num("height", issues);
    let fx = num("fx", issues);
    let fy = num("fy", issues);
    let cx = num("cx", issues);
    let cy = num("cy", issues);
    let pose = match (v.get("world_from_camera"), v.get("look_at")) {
        (Some(p), None) => json::pose(p, &json::key(path, "world_from_camera"), issues),
        (None, Some(l)) => {
            let lp = json::key(path, "look_at");
            let eye = json::field(l, &lp, "eye", issues)
                .and_then(|x| json::numbers::<3>(x, &json::key(&lp, "eye"), issues));
            let target = json::field(l, &lp, "target", issues)
                .and_then(|x| json::numbers::<3>(x, &json::key(&lp, "target"), issues));
            let up = match l.get("up") {
                Some(x) => json::numbers::<3>(x, &json::key(&lp, "up"), issues),
                None => Some([0.0, 0.0, 1.0]),
            };
            let (eye, target, up) = (eye?, target?, up?);
            let pose = look_at(Point3::from(eye), Point3::from(target), Vector3::from(up));
            if pose.is_none() {
                issues.push(Issue::new(
                    lp,
                    "eye equals target, or the view direction is parallel to up",
                ));
            }
            pose
        }
        _ => {
            issues.push(Issue::new(
                path,
                "give exactly one of world_from_camera or look_at",
            ));
            None
        }
    };
    let (width, height, fx, fy, cx, cy, world_from_camera) =
        (width?, height?, fx?, fy?, cx?, cy?, pose?);
    if !(1.0..=8192.0).contains(&width)
        || !(1.0..=8192.0).contains(&height)
        || width.fract() != 0.0
        || height.fract() != 0.0
    {
        issues.push(Issue::new(
            intr_path,
            "width and height must be whole numbers of pixels in 1..=8192",
        ));
        return None;
    }
    if fx <= 0.0 || fy <= 0.0 {
        issues.push(Issue::new(intr_path, "fx and fy must be positive"));
        return None;
    }
    Some(Camera {
        name,
        width: width as u32,
        height: height as u32,
        fx,
        fy,
        cx,
        cy,
        world_from_camera,
    })
}

impl SceneIndex {
    /// Loads a scene file and every asset it names. Every problem found is reported at once, each naming
    /// the scene file and the field (JSON path); asset problems are listed under `entities[i].asset`.
    pub fn load(file: &Path) -> Result<SceneIndex, SceneError> {
        let text = std::fs::read_to_string(file).map_err(|source| SceneError::Io {
            file: file.to_path_buf(),
            source,
        })?;
        let v = json::parse(file, &text)?;
        let dir = file.parent().unwrap_or(Path::new("."));
        let mut issues = Vec::new();
        let index = Self::from_value(file, dir, &v, &mut issues);
        match index {
            Some(index) if issues.is_empty() => Ok(index),
            _ => Err(SceneError::Invalid {
                file: file.to_path_buf(),
                issues,
            }),
        }
    }

    fn from_value(
        file: &Path,
        dir: &Path,
        v: &Value,
        issues: &mut Vec<Issue>,
    ) -> Option<SceneIndex> {
        match v.get("format").and_then(Value::as_str) {
            Some(SCENE_FORMAT) => {}
            Some(other) => issues.push(Issue::new(
                "format",
                format!("unknown format {other:?} (expected {SCENE_FORMAT:?})"),
            )),
            None => issues.push(Issue::new(
                "format",
                format!("missing (expected {SCENE_FORMAT:?})"),
            )),
        }
        let task = json::string(v, "", "task", issues).unwrap_or_default();
        let description = v
            .get("description")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        let robot = v.get("robot").and_then(|r| {
            let urdf = json::string(r, "robot", "urdf", issues)?;
            let home = match r.get("home") {
                Some(h) => match h.as_array() {
                    Some(items) => items
                        .iter()
                        .enumerate()
                        .map(|(i, x)| json::number(x, &json::index("robot.home", i), issues))
                        .collect::<Option<Vec<f64>>>()?,
                    None => {
                        issues.push(Issue::new(
                            "robot.home",
                            "expected an array of joint positions",
                        ));
                        return None;
                    }
                },
                None => Vec::new(),
            };
            let fingers = match r.get("fingers") {
                Some(f) => json::number(f, "robot.fingers", issues)?,
                None => 0.04,
            };
            Some(RobotSpec {
                urdf: resolve(dir, &urdf),
                base_link: r
                    .get("base_link")
                    .and_then(Value::as_str)
                    .unwrap_or("panda_link0")
                    .to_string(),
                home,
                fingers,
            })
        });
        let camera =
            json::field(v, "", "camera", issues).and_then(|c| parse_camera(c, "camera", issues));
        let entities = Self::parse_entities(dir, v, issues);
        let declared: BTreeSet<String> = v
            .get("entities")
            .and_then(Value::as_array)
            .map(|items| {
                items
                    .iter()
                    .filter_map(|e| e.get("id")?.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default();
        let variation = v
            .get("variation")
            .map(|var| Self::parse_variation(var, &entities, &declared, issues))
            .unwrap_or(Variation {
                max_attempts: DEFAULT_MAX_ATTEMPTS,
                ..Variation::default()
            });
        let mut entities = entities;
        let optional: BTreeSet<String> = variation
            .presence
            .iter()
            .flat_map(|g| g.entities.iter().cloned())
            .collect();
        for e in &mut entities {
            e.optional = optional.contains(&e.id);
        }
        let camera = camera?;
        let nominal = Layout {
            seed: None,
            world_from_entity: entities
                .iter()
                .map(|e| (e.id.clone(), e.nominal_pose))
                .collect(),
            joint_positions: entities
                .iter()
                .filter(|e| !e.nominal_joints.is_empty())
                .map(|e| (e.id.clone(), e.nominal_joints.clone()))
                .collect(),
        };
        let index = SceneIndex {
            file: file.to_path_buf(),
            task,
            description,
            entities,
            camera,
            robot,
            variation,
            nominal,
        };
        if issues.is_empty() {
            for (a, b, what) in index.overlaps(&index.nominal) {
                let (Some(ea), Some(eb)) = (index.entity(&a), index.entity(&b)) else {
                    continue;
                };
                issues.push(Issue::new(
                    format!("entities[{}].pose", eb.file_index),
                    format!(
                        "entity {b:?} overlaps entity {a:?} (entities[{}]) at the initial state: {what}",
                        ea.file_index
                    ),
                ));
            }
        }
        Some(index)
    }

    fn parse_entities(dir: &Path, v: &Value, issues: &mut Vec<Issue>) -> Vec<Entity> {
        let mut out: Vec<Entity> = Vec::new();
        let Some(items) = json::field(v, "", "entities", issues).and_then(|e| {
            let a = e.as_array();
            if a.is_none() {
                issues.push(Issue::new(
                    "entities",
                    format!("expected an array, found {}", json::kind(e)),
                ));
            }
            a
        }) else {
            return out;
        };
        let mut cache: BTreeMap<PathBuf, Arc<Asset>> = BTreeMap::new();
        for (i, item) in items.iter().enumerate() {
            let path = json::index("entities", i);
            let id = json::string(item, &path, "id", issues);
            if let Some(id) = &id {
                if out.iter().any(|e| &e.id == id) {
                    issues.push(Issue::new(
                        json::key(&path, "id"),
                        format!("duplicate entity id {id:?}"),
                    ));
                }
            }
            let asset_path = json::string(item, &path, "asset", issues).map(|a| resolve(dir, &a));
            let asset = asset_path.as_ref().and_then(|p| {
                let apath = json::key(&path, "asset");
                if !p.is_file() {
                    issues.push(Issue::new(
                        apath,
                        format!("unknown asset: no file {}", p.display()),
                    ));
                    return None;
                }
                if let Some(a) = cache.get(p) {
                    return Some(a.clone());
                }
                match Asset::load(p) {
                    Ok(a) => {
                        let a = Arc::new(a);
                        cache.insert(p.clone(), a.clone());
                        Some(a)
                    }
                    Err(e) => {
                        let nested = e.to_string().replace("\n  ", "\n    ");
                        issues.push(Issue::new(apath, format!("bad asset: {nested}")));
                        None
                    }
                }
            });
            let pose = json::field(item, &path, "pose", issues)
                .and_then(|p| json::pose(p, &json::key(&path, "pose"), issues));
            let fixed = json::boolean(item, &path, "fixed", false, issues);
            let distractor = json::boolean(item, &path, "distractor", false, issues);
            if let (Some(t), Some(a)) = (item.get("type").and_then(Value::as_str), &asset) {
                if t != a.object_type {
                    issues.push(Issue::new(
                        json::key(&path, "type"),
                        format!("{t:?} does not match the asset's type {:?}", a.object_type),
                    ));
                }
            }
            let (Some(id), Some(asset), Some(asset_path), Some(pose)) =
                (id, asset, asset_path, pose)
            else {
                continue;
            };
            let mut nominal_joints: BTreeMap<String, f64> = asset
                .movable_joints()
                .map(|j| (j.name.clone(), 0.0))
                .collect();
            if let Some(joints) = item.get("joints") {
                let jpath = json::key(&path, "joints");
                match joints.as_object() {
                    Some(obj) => {
                        for (name, value) in obj {
                            let p = json::key(&jpath, name);
                            let Some(joint) = asset.movable_joints().find(|j| &j.name == name)
                            else {
                                issues.push(Issue::new(
                                    p,
                                    format!(
                                        "asset {} has no movable joint {name:?} (joints: {})",
                                        asset.model_name,
                                        asset
                                            .movable_joints()
                                            .map(|j| j.name.as_str())
                                            .collect::<Vec<_>>()
                                            .join(", ")
                                    ),
                                ));
                                continue;
                            };
                            let Some(q) = json::number(value, &p, issues) else {
                                continue;
                            };
                            if let Some(l) = joint.limits {
                                if !l.contains(q, 1e-9) {
                                    issues.push(Issue::new(
                                        p,
                                        format!(
                                            "{q} is outside the joint limits [{}, {}]",
                                            l.lower, l.upper
                                        ),
                                    ));
                                    continue;
                                }
                            }
                            nominal_joints.insert(name.clone(), q);
                        }
                    }
                    None => issues.push(Issue::new(
                        jpath,
                        "expected an object of joint positions by name",
                    )),
                }
            }
            out.push(Entity {
                id,
                asset_path,
                asset,
                fixed,
                distractor,
                optional: false,
                nominal_pose: pose,
                nominal_joints,
                file_index: i,
            });
        }
        out
    }

    fn parse_variation(
        v: &Value,
        entities: &[Entity],
        declared: &BTreeSet<String>,
        issues: &mut Vec<Issue>,
    ) -> Variation {
        let mut out = Variation {
            max_attempts: DEFAULT_MAX_ATTEMPTS,
            ..Variation::default()
        };
        let entity = |id: &str| entities.iter().find(|e| e.id == id);
        // An entity that is declared but failed to load already has an issue of its own.
        let missing = |id: &str| entity(id).is_none() && !declared.contains(id);
        if let Some(poses) = v.get("poses").and_then(Value::as_object) {
            for (id, spec) in poses {
                let p = json::key("variation.poses", id);
                if entity(id).is_none() {
                    if missing(id) {
                        issues.push(Issue::new(&p, format!("no entity {id:?}")));
                    }
                    continue;
                }
                let mut pv = PoseVariation::default();
                for (k, slot) in [
                    ("dx", &mut pv.dx),
                    ("dy", &mut pv.dy),
                    ("dz", &mut pv.dz),
                    ("dyaw", &mut pv.dyaw),
                ] {
                    if let Some(r) = spec
                        .get(k)
                        .and_then(|r| json::range(r, &json::key(&p, k), issues))
                    {
                        *slot = r;
                    }
                }
                if let Some(obj) = spec.as_object() {
                    for k in obj
                        .keys()
                        .filter(|k| !["dx", "dy", "dz", "dyaw"].contains(&k.as_str()))
                    {
                        issues.push(Issue::new(
                            json::key(&p, k),
                            "unknown field (dx, dy, dz, dyaw)",
                        ));
                    }
                }
                out.poses.insert(id.clone(), pv);
            }
        }
        if let Some(joints) = v.get("joints").and_then(Value::as_object) {
            for (id, spec) in joints {
                let p = json::key("variation.joints", id);
                let Some(e) = entity(id) else {
                    if missing(id) {
                        issues.push(Issue::new(&p, format!("no entity {id:?}")));
                    }
                    continue;
                };
                let Some(obj) = spec.as_object() else {
                    issues.push(Issue::new(&p, "expected an object of joint ranges by name"));
                    continue;
                };
                for (name, r) in obj {
                    let jp = json::key(&p, name);
                    let Some(joint) = e.asset.movable_joints().find(|j| &j.name == name) else {
                        issues.push(Issue::new(
                            &jp,
                            format!("entity {id:?} has no movable joint {name:?}"),
                        ));
                        continue;
                    };
                    let Some((lo, hi)) = json::range(r, &jp, issues) else {
                        continue;
                    };
                    if let Some(l) = joint.limits {
                        if !(l.contains(lo, 1e-9) && l.contains(hi, 1e-9)) {
                            issues.push(Issue::new(
                                &jp,
                                format!(
                                    "[{lo}, {hi}] leaves the joint limits [{}, {}]",
                                    l.lower, l.upper
                                ),
                            ));
                            continue;
                        }
                    }
                    out.joints
                        .entry(id.clone())
                        .or_default()
                        .insert(name.clone(), (lo, hi));
                }
            }
        }
        if let Some(groups) = v.get("presence").and_then(Value::as_array) {
            for (g, group) in groups.iter().enumerate() {
                let p = json::index("variation.presence", g);
                let names: Vec<String> = match group.get("entities").and_then(Value::as_array) {
                    Some(items) => items
                        .iter()
                        .filter_map(|x| x.as_str().map(str::to_string))
                        .collect(),
                    None => {
                        issues.push(Issue::new(
                            json::key(&p, "entities"),
                            "expected an array of entity ids",
                        ));
                        continue;
                    }
                };
                for (k, n) in names.iter().enumerate() {
                    if missing(n) {
                        issues.push(Issue::new(
                            json::index(&json::key(&p, "entities"), k),
                            format!("no entity {n:?}"),
                        ));
                    }
                }
                let Some(count) = json::field(group, &p, "count", issues)
                    .and_then(|c| count_range(c, &json::key(&p, "count"), issues))
                else {
                    continue;
                };
                if count.1 > names.len() {
                    issues.push(Issue::new(
                        json::key(&p, "count"),
                        format!("at most {} entities can be present", names.len()),
                    ));
                    continue;
                }
                out.presence.push(PresenceGroup {
                    entities: names,
                    count,
                });
            }
        }
        if let Some(m) = v.get("max_attempts") {
            match m.as_u64() {
                Some(n) if n > 0 => out.max_attempts = n as usize,
                _ => issues.push(Issue::new(
                    "variation.max_attempts",
                    "expected a positive whole number",
                )),
            }
        }
        out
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

    fn entity_or_err(&self, id: &str) -> Result<&Entity, QueryError> {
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
        let root_from_link =
            e.asset
                .root_from_link(link, q)
                .map_err(|joint| QueryError::MissingJoint {
                    entity: entity.into(),
                    joint,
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

    /// The index as plain JSON, for grounding prompts and tools: entities (type, flags, asset, links,
    /// joints with limits, parts with their regions in link frames) and the camera; poses are row-major 4x4.
    pub fn to_json(&self) -> Value {
        use super::layout::matrix_row_major;
        let entities: Vec<Value> = self
            .entities
            .iter()
            .map(|e| {
                let joints: Vec<Value> = e
                    .asset
                    .movable_joints()
                    .map(|j| {
                        let (lower, upper) = j.limits.map(|l| (l.lower, l.upper)).unwrap_or_default();
                        serde_json::json!({
                            "name": j.name, "type": j.kind, "parent": j.parent, "child": j.child,
                            "axis": [j.axis.x, j.axis.y, j.axis.z], "lower": lower, "upper": upper,
                        })
                    })
                    .collect();
                let parts: Vec<Value> = e
                    .asset
                    .parts
                    .values()
                    .map(|p| {
                        let region = p.region.as_ref().map(|r| {
                            serde_json::json!({
                                "kind": r.kind,
                                "shape": r.shape.to_json(),
                                "link_from_region": matrix_row_major(&r.link_from_region),
                                "axis": r.axis.map(|a| [a.x, a.y, a.z]),
                                "normal": r.normal_local().map(|n| [n.x, n.y, n.z]),
                            })
                        });
                        serde_json::json!({
                            "name": p.name, "link": p.link, "parent": p.parent,
                            "joint": e.asset.moving_joint(&p.link).map(|j| j.name.clone()),
                            "collision_pieces": p.collisions.len(), "region": region,
                        })
                    })
                    .collect();
                serde_json::json!({
                    "id": e.id, "type": e.object_type(), "description": e.asset.description,
                    "asset": e.asset_path.to_string_lossy(), "fixed": e.fixed, "distractor": e.distractor,
                    "optional": e.optional, "links": e.asset.links.keys().collect::<Vec<_>>(),
                    "joints": joints, "parts": parts,
                })
            })
            .collect();
        serde_json::json!({
            "format": SCENE_FORMAT,
            "file": self.file.to_string_lossy(),
            "task": self.task,
            "description": self.description,
            "camera": self.camera.to_json(),
            "entities": entities,
        })
    }

    // ----- layouts -----------------------------------------------------------------------------------

    /// Pairs of present entities whose collision pieces overlap by more than [`OVERLAP_TOLERANCE_M`]:
    /// `(entity_a, entity_b, "piece_a vs piece_b")`, `a` before `b` in file order. Two pieces overlap when
    /// their world bounding boxes do and no separating axis is found among the world axes, the direction
    /// between their centroids and 16 horizontal directions (conservative: a reported overlap may be a
    /// near miss of curved pieces; a real overlap is never missed).
    pub fn overlaps(&self, layout: &Layout) -> Vec<(String, String, String)> {
        let pieces: Vec<(&Entity, Vec<Piece>)> = self
            .entities
            .iter()
            .filter(|e| layout.is_present(&e.id))
            .map(|e| {
                let list = self
                    .entity_collision_meshes(layout, &e.id)
                    .unwrap_or_default()
                    .into_iter()
                    .filter_map(|(name, m)| Piece::new(name, m.vertices))
                    .collect();
                (e, list)
            })
            .collect();
        let mut out = Vec::new();
        for (i, (ea, pa)) in pieces.iter().enumerate() {
            for (eb, pb) in pieces.iter().skip(i + 1) {
                let hit = pa.iter().find_map(|a| {
                    pb.iter()
                        .find(|b| a.overlaps(b, OVERLAP_TOLERANCE_M))
                        .map(|b| format!("{} vs {}", a.name, b.name))
                });
                if let Some(what) = hit {
                    out.push((ea.id.clone(), eb.id.clone(), what));
                }
            }
        }
        out
    }

    /// Samples a layout x0 from the scene's variation: presence per group, pose offsets and joint positions
    /// uniformly in their ranges, rejecting layouts with overlapping entities. Deterministic: the same seed
    /// gives the same layout (ChaCha8, seeded explicitly).
    pub fn sample_layout(&self, seed: u64) -> Result<Layout, LayoutError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut last = String::new();
        let attempts = self.variation.max_attempts.max(1);
        for _ in 0..attempts {
            let layout = self.draw(&mut rng, seed);
            match self.overlaps(&layout).into_iter().next() {
                None => return Ok(layout),
                Some((a, b, what)) => last = format!("{a} and {b}: {what}"),
            }
        }
        Err(LayoutError::Exhausted {
            seed,
            attempts,
            last_overlap: last,
        })
    }

    fn draw(&self, rng: &mut ChaCha8Rng, seed: u64) -> Layout {
        let mut absent: BTreeSet<&str> = BTreeSet::new();
        for group in &self.variation.presence {
            let (lo, hi) = group.count;
            let n = rng.random_range(lo..=hi);
            let mut names: Vec<&str> = group.entities.iter().map(String::as_str).collect();
            names.shuffle(rng);
            absent.extend(names.iter().skip(n).copied());
        }
        let mut sample = |(lo, hi): (f64, f64)| {
            if lo < hi {
                rng.random_range(lo..=hi)
            } else {
                lo
            }
        };
        let mut world_from_entity = BTreeMap::new();
        let mut joint_positions = BTreeMap::new();
        for e in &self.entities {
            // Draw for every entity (present or not) so that one entity's presence does not shift the
            // others' draws.
            let pose = match self.variation.poses.get(&e.id) {
                Some(v) => {
                    let (dx, dy, dz, dyaw) =
                        (sample(v.dx), sample(v.dy), sample(v.dz), sample(v.dyaw));
                    offset_pose(&e.nominal_pose, dx, dy, dz, dyaw)
                }
                None => e.nominal_pose,
            };
            let mut q = e.nominal_joints.clone();
            if let Some(ranges) = self.variation.joints.get(&e.id) {
                for (name, r) in ranges {
                    q.insert(name.clone(), sample(*r));
                }
            }
            if absent.contains(e.id.as_str()) {
                continue;
            }
            world_from_entity.insert(e.id.clone(), pose);
            if !q.is_empty() {
                joint_positions.insert(e.id.clone(), q);
            }
        }
        Layout {
            seed: Some(seed),
            world_from_entity,
            joint_positions,
        }
    }
}
