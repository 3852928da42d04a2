//! The scene's Drake side through the bridge (`knowdemo_bridge.scene`): link and part poses of the plant
//! built from the same scene file, a rest check (contact penetrations and how far things move in a short
//! simulation with nothing commanded), and a render from the task camera. Requests and replies are JSON;
//! poses cross as row-major 4x4 matrices in the world frame.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use knowdemo_ffi::{Bridge, BridgeError};
use nalgebra::Isometry3;
use serde_json::{json, Value};

use crate::scene::{pose_from_row_major, Layout, SceneIndex};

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
    let file = std::fs::canonicalize(&index.file).unwrap_or_else(|_| index.file.clone());
    json!({
        "scene": file.to_string_lossy(),
        "layout": layout.to_json(),
        "robot": robot,
    })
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
