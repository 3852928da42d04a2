//! The scene's Drake side through the bridge (`knowdemo_bridge.scene`): link and part poses of the plant
//! built from the scene, a rest check (contact penetrations and how far things move in a short simulation
//! with nothing commanded), and a render from the task camera. The bridge reads no scene file: every call
//! carries the scene as Rust resolved it ([`BridgeScene`]) and the numeric settings
//! ([`SceneCallSettings`]). Requests and replies are JSON; poses cross as row-major 4x4 matrices in the
//! world frame.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use knowdemo_ffi::{Bridge, BridgeError};
use nalgebra::Isometry3;
use serde_json::{json, Value};

use crate::scene::{matrix_row_major, pose_from_row_major, Layout, SceneError, SceneIndex};
use crate::validate::{ContactModel, PlantSettings};

/// A scene as the bridge builds it: what Rust resolved from the scene file and its assets.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BridgeScene {
    /// The scene file, as an identity (the bridge keys its planning worlds by it; it never reads it).
    pub file: PathBuf,
    /// The entities in file order.
    pub entities: Vec<BridgeEntity>,
    /// The task camera ([`crate::scene::Camera::to_json`]).
    pub camera: Value,
    /// The scene's robot block, or the Panda's defaults ([`robot_of`]).
    pub robot: BridgeRobot,
}

/// An entity of a [`BridgeScene`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BridgeEntity {
    pub id: String,
    /// The asset's URDF, an absolute path.
    pub urdf: PathBuf,
    /// Welded to the world (furniture) rather than a free body.
    pub fixed: bool,
    /// World from the asset's root link at the nominal state, row-major 4x4.
    pub world_from_entity: Vec<f64>,
    /// Every movable joint's nominal position (m or rad).
    pub joints: BTreeMap<String, f64>,
    /// The asset's parts by name.
    pub parts: Vec<BridgePart>,
    /// Physics only: not drawn over a camera's background (the key is left out when false, so a scene
    /// without such entities sends what it always sent).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub physics_only: bool,
}

/// A part of a [`BridgeEntity`]: the Drake frame `part:<name>` on its link.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BridgePart {
    pub name: String,
    /// The link that carries the part.
    pub link: String,
    /// The region frame in the link frame, row-major 4x4 (`None`: the part is the link frame).
    pub link_from_region: Option<Vec<f64>>,
}

/// The robot block of a [`BridgeScene`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BridgeRobot {
    /// The robot's URDF, an absolute path (the bridge prefers the prepared Panda when there is one).
    pub urdf: PathBuf,
    /// The base link, welded at the world origin.
    pub base_link: String,
    /// The arm's home configuration (rad).
    pub home: Vec<f64>,
    /// The finger opening at home (m, each finger).
    pub fingers: f64,
}

/// An absolute path without `.` and `..`: the file's canonical path when it exists.
fn absolute(p: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(p) {
        return c;
    }
    let joined = match std::env::current_dir() {
        Ok(cwd) if p.is_relative() => cwd.join(p),
        _ => p.to_path_buf(),
    };
    let mut out = PathBuf::new();
    for c in joined.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// The scene of `index` as the bridge builds it.
pub fn bridge_scene(index: &SceneIndex) -> BridgeScene {
    let entities = index
        .entities()
        .iter()
        .map(|e| BridgeEntity {
            id: e.id.clone(),
            urdf: absolute(&e.asset_path),
            fixed: e.fixed,
            world_from_entity: matrix_row_major(&e.nominal_pose),
            joints: e.nominal_joints.clone(),
            parts: e
                .asset
                .parts
                .values()
                .map(|p| BridgePart {
                    name: p.name.clone(),
                    link: p.link.clone(),
                    link_from_region: p
                        .region
                        .as_ref()
                        .map(|r| matrix_row_major(&r.link_from_region)),
                })
                .collect(),
            physics_only: e.physics_only,
        })
        .collect();
    BridgeScene {
        file: absolute(&index.file),
        entities,
        camera: index.camera.to_json(),
        robot: robot_of(index),
    }
}

/// The robot a scene is built around: its `robot` block, or (the block is optional) the Panda based at
/// `panda_link0`, at its home configuration with the fingers open, as `docs/scene-format.md` documents.
/// The URDF is the prepared Panda ([`crate::backend::prepared_panda_urdf`]) whenever `scripts/setup` has
/// written it, as the bridge builds it, so a task folder anywhere on disk finds it; the block's `urdf` is
/// the fallback.
pub fn robot_of(index: &SceneIndex) -> BridgeRobot {
    let prepared = crate::backend::prepared_panda_urdf();
    let urdf = |declared: Option<&Path>| match declared {
        Some(d) if !prepared.is_file() => absolute(d),
        _ => prepared.clone(),
    };
    match &index.robot {
        Some(r) => BridgeRobot {
            urdf: urdf(Some(&r.urdf)),
            base_link: r.base_link.clone(),
            home: r.home.to_vec(),
            fingers: r.fingers,
        },
        None => BridgeRobot {
            urdf: urdf(None),
            base_link: crate::robot::BASE_LINK.to_string(),
            home: crate::robot::HOME.to_vec(),
            fingers: crate::robot::FINGERS_OPEN_M,
        },
    }
}

/// The bridge's scene of the scene file `file` (loaded here: the simulation and planning requests name
/// their scene by its file).
///
/// Errors: the [`SceneError`] of loading the file.
pub fn bridge_scene_of(file: &Path) -> Result<BridgeScene, SceneError> {
    SceneIndex::load(file).map(|index| bridge_scene(&index))
}

/// The numeric settings of the scene calls (the bridge has none of its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneCallSettings {
    /// The discrete plant's step, s (the rest check simulates with it).
    pub time_step_s: f64,
    pub contact_model: ContactModel,
    /// SAP's near-rigid threshold (dimensionless).
    pub sap_near_rigid_threshold: f64,
    /// Penetrations shallower than this are resting contact, not reported by the rest check, m.
    pub penetration_report_m: f64,
    /// How often the rest check samples each body's displacement, s.
    pub rest_sample_period_s: f64,
    pub plant: PlantSettings,
}

impl SceneCallSettings {
    /// The settings as the bridge reads them (request keys).
    pub fn to_json(&self) -> Value {
        json!({
            "time_step": self.time_step_s,
            "contact_model": self.contact_model.as_str(),
            "sap_near_rigid_threshold": self.sap_near_rigid_threshold,
            "plant": self.plant,
            "penetration_report_m": self.penetration_report_m,
            "sample_period_s": self.rest_sample_period_s,
        })
    }
}

impl Default for SceneCallSettings {
    fn default() -> Self {
        SceneCallSettings {
            time_step_s: 1e-3,
            contact_model: ContactModel::HydroelasticWithFallback,
            sap_near_rigid_threshold: 1.0,
            penetration_report_m: 1e-4,
            rest_sample_period_s: 0.02,
            plant: PlantSettings::default(),
        }
    }
}

/// Scene calls run one at a time: pydrake releases the GIL inside long calls (simulation, rendering), and
/// a VTK render concurrent with another Drake call crashed the process (SIGSEGV) in tests.
static DRAKE_SCENE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Holds the one-at-a-time lock of the Drake scene calls (the contact simulation takes it too).
pub(crate) fn drake_lock() -> std::sync::MutexGuard<'static, ()> {
    DRAKE_SCENE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn call(name: &'static str, function: &str, req: &Value) -> Result<Value, SceneBackendError> {
    let bridge = Bridge::get()?;
    let _one_at_a_time = DRAKE_SCENE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    Ok(knowdemo_ffi::json::call(
        bridge, name, "scene", function, req,
    )?)
}

/// Errors of the scene calls: the bridge failed, or its reply is not what the call expects.
#[derive(Debug, thiserror::Error)]
pub enum SceneBackendError {
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    #[error("{call}: unexpected reply: {message}")]
    Reply { call: &'static str, message: String },
}

/// Link and part poses computed by Drake.
#[derive(Debug, Clone, PartialEq)]
pub struct DrakePoses {
    /// `entity/link` -> world from link.
    pub links: BTreeMap<String, Isometry3<f64>>,
    /// `entity/part` -> world from part (Drake frames fixed to the link at the part's region frame).
    pub parts: BTreeMap<String, Isometry3<f64>>,
    /// Whether the robot was in the plant.
    pub robot: bool,
}

/// One contact penetration in Drake's geometry query.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct Penetration {
    pub a: String,
    pub b: String,
    pub depth_m: f64,
}

/// The rest check: penetrations at the start and how far each entity moved.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct RestReport {
    pub duration_s: f64,
    pub robot: bool,
    /// Penetrations deeper than the bridge's reporting threshold at t = 0.
    pub penetrations: Vec<Penetration>,
    /// Per entity: the largest displacement of any point of its bodies' bounding boxes over the run (m).
    pub max_displacement_m: BTreeMap<String, f64>,
    /// Per `entity/joint`: the largest change of the joint position over the run (m or rad).
    pub max_joint_motion: BTreeMap<String, f64>,
}

/// A joint as Drake parsed it.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct DrakeJoint {
    /// `prismatic` or `revolute`.
    #[serde(rename = "type")]
    pub kind: String,
    pub lower: f64,
    pub upper: f64,
    /// In the joint frame.
    pub axis: [f64; 3],
    pub parent: String,
    pub child: String,
    pub damping: f64,
}

/// A body as Drake parsed it.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct DrakeBody {
    pub mass_kg: f64,
    /// A free (floating-base) body rather than welded or articulated.
    pub free: bool,
}

/// What Drake made of a scene: joints by `entity/joint`, bodies by `entity/link`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct DrakeModel {
    pub joints: std::collections::BTreeMap<String, DrakeJoint>,
    pub bodies: std::collections::BTreeMap<String, DrakeBody>,
    pub robot: bool,
}

/// The joints and bodies of Drake's plant of the layout.
pub fn describe(
    index: &SceneIndex,
    layout: &Layout,
    robot: bool,
) -> Result<DrakeModel, SceneBackendError> {
    const CALL: &str = "scene.describe";
    let reply = call(CALL, "describe", &request(index, layout, robot))?;
    serde_json::from_value(reply).map_err(|e| SceneBackendError::Reply {
        call: CALL,
        message: e.to_string(),
    })
}

/// What a render wrote.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct RenderReport {
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
    pub robot: bool,
}

fn request(index: &SceneIndex, layout: &Layout, robot: bool) -> Value {
    let mut req = SceneCallSettings::default().to_json();
    req["scene"] = json!(bridge_scene(index));
    req["layout"] = layout.to_json();
    req["robot"] = json!(robot);
    req
}

fn poses(
    call: &'static str,
    v: &Value,
    key: &str,
) -> Result<BTreeMap<String, Isometry3<f64>>, SceneBackendError> {
    let Some(obj) = v.get(key).and_then(Value::as_object) else {
        return Err(SceneBackendError::Reply {
            call,
            message: format!("no object {key:?}"),
        });
    };
    obj.iter()
        .map(|(name, m)| {
            let nums: Option<Vec<f64>> = m
                .as_array()
                .map(|a| a.iter().filter_map(Value::as_f64).collect());
            nums.as_deref()
                .and_then(pose_from_row_major)
                .map(|p| (name.clone(), p))
                .ok_or_else(|| SceneBackendError::Reply {
                    call,
                    message: format!("{key}.{name} is not 16 numbers"),
                })
        })
        .collect()
}

/// Drake's world-from-link and world-from-part poses for a layout (`robot`: add the prepared Panda).
pub fn part_poses(
    index: &SceneIndex,
    layout: &Layout,
    robot: bool,
) -> Result<DrakePoses, SceneBackendError> {
    const CALL: &str = "scene.poses";
    let reply = call(CALL, "part_poses", &request(index, layout, robot))?;
    Ok(DrakePoses {
        links: poses(CALL, &reply, "links")?,
        parts: poses(CALL, &reply, "parts")?,
        robot: reply.get("robot").and_then(Value::as_bool).unwrap_or(false),
    })
}

/// Simulates the layout for `duration_s` with nothing commanded (the robot, when added, locked at its
/// home configuration) and reports penetrations and motion.
pub fn check_rest(
    index: &SceneIndex,
    layout: &Layout,
    robot: bool,
    duration_s: f64,
) -> Result<RestReport, SceneBackendError> {
    const CALL: &str = "scene.rest";
    let mut req = request(index, layout, robot);
    req["duration_s"] = json!(duration_s);
    let reply = call(CALL, "check_rest", &req)?;
    serde_json::from_value(reply).map_err(|e| SceneBackendError::Reply {
        call: CALL,
        message: e.to_string(),
    })
}

/// Renders the layout from the scene's camera to a PNG at `output` (Drake RenderEngineVtk).
pub fn render(
    index: &SceneIndex,
    layout: &Layout,
    robot: bool,
    output: &Path,
) -> Result<RenderReport, SceneBackendError> {
    const CALL: &str = "scene.render";
    let mut req = request(index, layout, robot);
    req["camera"] = index.camera.to_json();
    req["output"] = json!(output.to_string_lossy());
    let reply = call(CALL, "render", &req)?;
    serde_json::from_value(reply).map_err(|e| SceneBackendError::Reply {
        call: CALL,
        message: e.to_string(),
    })
}
