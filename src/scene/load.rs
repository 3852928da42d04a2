//! Loading a scene file into a [`SceneIndex`]: the records of [`super::file`] read one by one, then
//! checked (format, camera, robot, every entity's asset, pose and joints, the variation against the
//! entities and their joint limits, overlaps at the nominal state). Every problem is reported at once, each
//! naming the scene file and the field (JSON path); asset problems are listed under `entities[i].asset`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Point3, Vector3};

use super::asset::Asset;
use super::background::Background;
use super::error::{Issue, SceneError};
use super::file::{CameraBlock, EntityBlock, RobotBlock, SceneFile, VariationBlock};
use super::index::{look_at, Camera, Entity, RobotSpec, SceneIndex, SCENE_FORMAT};
use super::json::{self, values, Document, Finite, Record};
use super::layout::{Layout, PoseVariation, PresenceGroup, Variation};
use super::parts::suggestion;
use crate::knowledge::push_key;
use crate::robot;

/// Default rejection-sampling attempts for a layout.
pub const DEFAULT_MAX_ATTEMPTS: usize = 200;

fn resolve(dir: &Path, p: &str) -> PathBuf {
    let path = Path::new(p);
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        dir.join(path)
    }
}

fn non_empty(s: String, path: &str, issues: &mut Vec<Issue>) -> Option<String> {
    if s.is_empty() {
        issues.push(Issue::new(path, "must not be empty"));
        return None;
    }
    Some(s)
}

impl SceneIndex {
    /// Loads a scene file and every asset it names. Every problem found is reported at once, each naming
    /// the scene file and the field (JSON path); asset problems are listed under `entities[i].asset`.
    /// A top level that is not a scene object (unknown or missing fields there) is reported alone.
    ///
    /// Errors: [`SceneError::Io`], [`SceneError::Syntax`], [`SceneError::Invalid`].
    pub fn load(file: &Path) -> Result<SceneIndex, SceneError> {
        SceneIndex::from_document(Document::open(file)?, &mut BTreeMap::new())
    }

    /// [`SceneIndex::load`] of the text of `file` (which names the file in errors and locates the assets
    /// it names), with the assets already loaded from `assets` and the ones loaded here added to it.
    /// For callers that read many versions of a scene over unchanged assets (the fuzz harness).
    ///
    /// Errors: as [`SceneIndex::load`].
    pub(crate) fn from_text_with_assets(
        file: &Path,
        text: String,
        assets: &mut BTreeMap<PathBuf, Arc<Asset>>,
    ) -> Result<SceneIndex, SceneError> {
        SceneIndex::from_document(Document::parse(file, text)?, assets)
    }

    fn from_document(
        doc: Document,
        assets: &mut BTreeMap<PathBuf, Arc<Asset>>,
    ) -> Result<SceneIndex, SceneError> {
        let file = doc.file().to_path_buf();
        let dir = file.parent().unwrap_or(Path::new("."));
        let mut issues = Vec::new();
        let index = doc
            .read::<SceneFile>("$", &mut issues)
            .and_then(|top| from_file(&doc, dir, top, assets, &mut issues));
        match index {
            Some(index) if issues.is_empty() => Ok(index),
            _ => Err(SceneError::Invalid { file, issues }),
        }
    }
}

fn from_file(
    doc: &Document,
    dir: &Path,
    top: SceneFile,
    assets: &mut BTreeMap<PathBuf, Arc<Asset>>,
    issues: &mut Vec<Issue>,
) -> Option<SceneIndex> {
    json::check_format(&top.format, SCENE_FORMAT, issues);
    let task = non_empty(top.task, "task", issues).unwrap_or_default();
    let robot = top
        .robot
        .and_then(|r| doc.record(&r, "$.robot", issues))
        .and_then(|r| robot_spec(dir, r, issues));
    let camera = doc
        .record(&top.camera, "$.camera", issues)
        .and_then(|c| camera(dir, c, issues));
    let mut declared = BTreeSet::new();
    let mut entities = Vec::new();
    for (i, record) in top.entities.iter().enumerate() {
        let at = format!("$.entities[{i}]");
        declared.extend(doc.peek::<String>(&format!("{at}.id")));
        let Some(block) = doc.record(record, &at, issues) else {
            continue;
        };
        if let Some(e) = entity(dir, i, block, &entities, assets, issues) {
            entities.push(e);
        }
    }
    let variation = match top.variation {
        Some(v) => variation(doc, &v, &entities, &declared, issues),
        None => Variation {
            max_attempts: DEFAULT_MAX_ATTEMPTS,
            ..Variation::default()
        },
    };
    let optional: BTreeSet<&String> = variation
        .presence
        .iter()
        .flat_map(|g| g.entities.iter())
        .collect();
    for e in &mut entities {
        e.optional = optional.contains(&e.id);
    }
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
        file: doc.file().to_path_buf(),
        task,
        description: top.description,
        entities,
        camera: camera?,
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

fn robot_spec(dir: &Path, r: RobotBlock, issues: &mut Vec<Issue>) -> Option<RobotSpec> {
    let urdf = non_empty(r.urdf, "robot.urdf", issues)?;
    Some(RobotSpec {
        urdf: resolve(dir, &urdf),
        base_link: r.base_link.unwrap_or_else(|| robot::BASE_LINK.to_string()),
        home: home(&r.home, issues)?,
        fingers: fingers(r.fingers, issues)?,
    })
}

/// `robot.home`: the Panda's home when absent, else one angle per arm joint inside its limits.
fn home(given: &[Finite], issues: &mut Vec<Issue>) -> Option<[f64; robot::ARM_DOF]> {
    if given.is_empty() {
        return Some(robot::HOME);
    }
    let Ok(q) = <[Finite; robot::ARM_DOF]>::try_from(given) else {
        issues.push(Issue::new(
            "robot.home",
            format!(
                "gives {} angles; the Panda has {} arm joints ({})",
                given.len(),
                robot::ARM_DOF,
                robot::JOINT_NAMES.join(", ")
            ),
        ));
        return None;
    };
    let q = q.map(|x| x.0);
    let mut ok = true;
    for (i, &v) in q.iter().enumerate() {
        let (lo, hi) = (robot::POSITION_MIN_RAD[i], robot::POSITION_MAX_RAD[i]);
        if !(lo..=hi).contains(&v) {
            issues.push(Issue::new(
                format!("robot.home[{i}]"),
                format!(
                    "{v} rad is outside {}'s limits [{lo}, {hi}] rad",
                    robot::JOINT_NAMES[i]
                ),
            ));
            ok = false;
        }
    }
    ok.then_some(q)
}

/// `robot.fingers`: the opening of each finger, 0..=half the gripper's width (default: open).
fn fingers(given: Option<Finite>, issues: &mut Vec<Issue>) -> Option<f64> {
    let f = given.map_or(robot::FINGERS_OPEN_M, |f| f.0);
    let max = robot::GRIPPER_MAX_WIDTH_M / 2.0;
    if !(0.0..=max).contains(&f) {
        issues.push(Issue::new(
            "robot.fingers",
            format!("{f} m is outside 0..={max} m (each finger)"),
        ));
        return None;
    }
    Some(f)
}

fn camera(dir: &Path, c: CameraBlock, issues: &mut Vec<Issue>) -> Option<Camera> {
    let pose = match (c.world_from_camera, c.look_at) {
        (Some(p), None) => Some(p.isometry()),
        (None, Some(l)) => {
            let up = l.up.map(values).unwrap_or([0.0, 0.0, 1.0]);
            let pose = look_at(
                Point3::from(values(l.eye)),
                Point3::from(values(l.target)),
                Vector3::from(up),
            );
            if pose.is_none() {
                issues.push(Issue::new(
                    "camera.look_at",
                    "eye equals target, or the view direction is parallel to up",
                ));
            }
            pose
        }
        _ => {
            issues.push(Issue::new(
                "camera",
                "give exactly one of world_from_camera or look_at",
            ));
            None
        }
    };
    let i = c.intrinsics;
    let (width, height) = (i.width.0, i.height.0);
    if !(1.0..=8192.0).contains(&width)
        || !(1.0..=8192.0).contains(&height)
        || width.fract() != 0.0
        || height.fract() != 0.0
    {
        issues.push(Issue::new(
            "camera.intrinsics",
            "width and height must be whole numbers of pixels in 1..=8192",
        ));
        return None;
    }
    if i.fx.0 <= 0.0 || i.fy.0 <= 0.0 {
        issues.push(Issue::new(
            "camera.intrinsics",
            "fx and fy must be positive",
        ));
        return None;
    }
    let mut camera = Camera {
        name: c.name.unwrap_or_else(|| "task_camera".to_string()),
        width: width as u32,
        height: height as u32,
        fx: i.fx.0,
        fy: i.fy.0,
        cx: i.cx.0,
        cy: i.cy.0,
        world_from_camera: pose?,
        background: None,
    };
    if let Some(b) = c.background {
        let rel = non_empty(b, "camera.background", issues)?;
        match Background::for_camera(&resolve(dir, &rel), &camera) {
            Ok(b) => camera.background = Some(b),
            Err(e) => {
                issues.push(Issue::new("camera.background", e));
                return None;
            }
        }
    }
    Some(camera)
}

/// The asset at `path` (loaded once per file: `cache`), or an issue at `at`.
fn load_asset(
    path: &Path,
    at: &str,
    cache: &mut BTreeMap<PathBuf, Arc<Asset>>,
    issues: &mut Vec<Issue>,
) -> Option<Arc<Asset>> {
    if !path.is_file() {
        issues.push(Issue::new(
            at,
            format!("unknown asset: no file {}", path.display()),
        ));
        return None;
    }
    if let Some(a) = cache.get(path) {
        return Some(a.clone());
    }
    match Asset::load(path) {
        Ok(a) => {
            let a = Arc::new(a);
            cache.insert(path.to_path_buf(), a.clone());
            Some(a)
        }
        Err(e) => {
            let nested = e.to_string().replace("\n  ", "\n    ");
            issues.push(Issue::new(at, format!("bad asset: {nested}")));
            None
        }
    }
}

fn entity(
    dir: &Path,
    i: usize,
    block: EntityBlock,
    before: &[Entity],
    cache: &mut BTreeMap<PathBuf, Arc<Asset>>,
    issues: &mut Vec<Issue>,
) -> Option<Entity> {
    let path = format!("entities[{i}]");
    let id = non_empty(block.id, &format!("{path}.id"), issues);
    if let Some(id) = &id {
        if before.iter().any(|e| &e.id == id) {
            issues.push(Issue::new(
                format!("{path}.id"),
                format!("duplicate entity id {id:?}"),
            ));
        }
    }
    let asset_path =
        non_empty(block.asset, &format!("{path}.asset"), issues).map(|a| resolve(dir, &a));
    let asset = asset_path
        .as_ref()
        .and_then(|p| load_asset(p, &format!("{path}.asset"), cache, issues));
    if let (Some(t), Some(a)) = (&block.object_type, &asset) {
        if *t != a.object_type {
            issues.push(Issue::new(
                format!("{path}.type"),
                format!("{t:?} does not match the asset's type {:?}", a.object_type),
            ));
        }
    }
    let (id, asset, asset_path) = (id?, asset?, asset_path?);
    let mut nominal_joints: BTreeMap<String, f64> = asset
        .movable_joints()
        .map(|j| (j.name.clone(), 0.0))
        .collect();
    for (name, Finite(q)) in block.joints {
        let p = format!("{path}.joints.{name}");
        let Some(joint) = asset.movable_joints().find(|j| j.name == name) else {
            let known: Vec<&str> = asset.movable_joints().map(|j| j.name.as_str()).collect();
            issues.push(Issue::new(
                p,
                format!(
                    "asset {} has no movable joint {name:?} (joints: {}){}",
                    asset.model_name,
                    known.join(", "),
                    suggestion(&name, known.iter().copied()),
                ),
            ));
            continue;
        };
        if let Some(l) = joint.limits {
            if !l.contains(q, 1e-9) {
                issues.push(Issue::new(
                    p,
                    format!("{q} is outside the joint limits [{}, {}]", l.lower, l.upper),
                ));
                continue;
            }
        }
        nominal_joints.insert(name, q);
    }
    Some(Entity {
        id,
        asset_path,
        asset,
        fixed: block.fixed,
        distractor: block.distractor,
        optional: false,
        nominal_pose: block.pose.isometry(),
        nominal_joints,
        file_index: i,
        physics_only: block.physics_only,
    })
}

/// Reads `variation`; `declared` holds every entity id written in the file (an entity that failed to load
/// already has an issue of its own, so it is not "unknown" here).
fn variation(
    doc: &Document,
    record: &Record<VariationBlock>,
    entities: &[Entity],
    declared: &BTreeSet<String>,
    issues: &mut Vec<Issue>,
) -> Variation {
    let mut out = Variation {
        max_attempts: DEFAULT_MAX_ATTEMPTS,
        ..Variation::default()
    };
    let Some(block) = doc.record(record, "$.variation", issues) else {
        return out;
    };
    let entity = |id: &str| entities.iter().find(|e| e.id == id);
    let unknown = |id: &str, p: &str, issues: &mut Vec<Issue>| {
        if !declared.contains(id) {
            issues.push(Issue::new(
                p,
                format!(
                    "no entity {id:?}{}",
                    suggestion(id, declared.iter().map(String::as_str))
                ),
            ));
        }
    };
    for (id, record) in &block.poses {
        let at = key("$.variation.poses", id);
        let p = json::issue_path(&at);
        let Some(ranges) = doc.record(record, &at, issues) else {
            continue;
        };
        if entity(id).is_none() {
            unknown(id, &p, issues);
            continue;
        }
        let mut pv = PoseVariation::default();
        for (k, slot, r) in [
            ("dx", &mut pv.dx, ranges.dx),
            ("dy", &mut pv.dy, ranges.dy),
            ("dz", &mut pv.dz, ranges.dz),
            ("dyaw", &mut pv.dyaw, ranges.dyaw),
        ] {
            if let Some(r) = r.and_then(|r| json::range(r, &format!("{p}.{k}"), issues)) {
                *slot = r;
            }
        }
        out.poses.insert(id.clone(), pv);
    }
    for (id, record) in &block.joints {
        let at = key("$.variation.joints", id);
        let p = json::issue_path(&at);
        let Some(ranges) = doc.record(record, &at, issues) else {
            continue;
        };
        let Some(e) = entity(id) else {
            unknown(id, &p, issues);
            continue;
        };
        for (name, r) in ranges {
            let jp = format!("{p}.{name}");
            let Some(joint) = e.asset.movable_joints().find(|j| j.name == name) else {
                issues.push(Issue::new(
                    &jp,
                    format!(
                        "entity {id:?} has no movable joint {name:?}{}",
                        suggestion(&name, e.asset.movable_joints().map(|j| j.name.as_str()))
                    ),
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
                .insert(name, (lo, hi));
        }
    }
    for (g, record) in block.presence.iter().enumerate() {
        let p = format!("variation.presence[{g}]");
        let Some(group) = doc.record(record, &format!("$.{p}"), issues) else {
            continue;
        };
        for (k, n) in group.entities.iter().enumerate() {
            unknown(n, &format!("{p}.entities[{k}]"), issues);
        }
        let Some(count) = count_range(group.count, &format!("{p}.count"), issues) else {
            continue;
        };
        if count.1 > group.entities.len() {
            issues.push(Issue::new(
                format!("{p}.count"),
                format!("at most {} entities can be present", group.entities.len()),
            ));
            continue;
        }
        out.presence.push(PresenceGroup {
            entities: group.entities,
            count,
        });
    }
    match block.max_attempts {
        Some(0) => issues.push(Issue::new(
            "variation.max_attempts",
            "expected a positive whole number",
        )),
        Some(n) => out.max_attempts = usize::try_from(n).unwrap_or(usize::MAX),
        None => {}
    }
    out
}

fn key(path: &str, k: &str) -> String {
    let mut p = path.to_string();
    push_key(&mut p, k);
    p
}

fn count_range(v: [Finite; 2], path: &str, issues: &mut Vec<Issue>) -> Option<(usize, usize)> {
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
