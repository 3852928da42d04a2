//! 3-D replays of recorded episodes through the bridge (`knowdemo_bridge.replay.static_html`, a JSON
//! call): the scene's plant with the Panda, posed frame by frame from an episode's joint states, gripper
//! width, object poses and the scene's articulated joints in Drake's Meshcat, exported as a self-contained
//! static HTML page.

use std::path::Path;

use knowdemo_ffi::{Bridge, BridgeError};
use nalgebra::Vector3;
use serde_json::{json, Value};

use crate::dataset::Episode;
use crate::scene::{matrix_row_major, SceneError};

use super::scene::{bridge_scene_of, drake_lock, SceneCallSettings};

/// Errors of the replay call.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    /// The scene file does not load.
    #[error("replay: {0}")]
    Scene(#[from] SceneError),
    #[error("replay: unexpected reply: {0}")]
    Reply(String),
}

/// A replay page as Meshcat exported it.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// The page (Meshcat's viewer script and the scene's meshes inlined).
    pub html: String,
    /// Frames recorded.
    pub frames: usize,
    /// Last frame time minus first, seconds.
    pub duration_s: f64,
}

/// The per-frame streams of `episode` as the bridge reads them (`frames` of the request).
fn frames_json(episode: &Episode) -> Value {
    let mut objects = serde_json::Map::new();
    let ids = episode
        .frames
        .first()
        .map(|f| f.world_from_objects.keys().cloned().collect::<Vec<_>>())
        .unwrap_or_default();
    for id in ids {
        let poses: Vec<Vec<f64>> = episode
            .frames
            .iter()
            .filter_map(|f| f.world_from_objects.get(&id).map(matrix_row_major))
            .collect();
        objects.insert(id, json!(poses));
    }
    let mut joints = serde_json::Map::new();
    let names = episode
        .frames
        .first()
        .map(|f| f.scene_joint_positions.keys().cloned().collect::<Vec<_>>())
        .unwrap_or_default();
    for name in names {
        let positions: Vec<f64> = episode
            .frames
            .iter()
            .filter_map(|f| f.scene_joint_positions.get(&name).copied())
            .collect();
        joints.insert(name, json!(positions));
    }
    json!({
        "time_s": episode.frames.iter().map(|f| f.time_s).collect::<Vec<_>>(),
        "q": episode.frames.iter().map(|f| f.joint_positions_rad.to_vec()).collect::<Vec<_>>(),
        "gripper_width_m": episode.frames.iter().map(|f| f.gripper_width_m).collect::<Vec<_>>(),
        "objects": objects,
        "joints": joints,
    })
}

/// The replay of `episode` in the scene of `scene_file` at the attempt's initial state `layout`
/// (`Layout::to_json`; `None`: the scene's nominal state), viewed from the episode's camera.
///
/// Errors: [`ReplayError::Scene`] when the scene does not load, the bridge's errors (a Python fault, an
/// episode whose object poses are not in every frame), a malformed reply.
pub fn replay(
    scene_file: &Path,
    layout: Option<&Value>,
    episode: &Episode,
) -> Result<Replay, ReplayError> {
    let mut request = SceneCallSettings::default().to_json();
    request["scene"] = json!(bridge_scene_of(scene_file)?);
    request["layout"] = layout.cloned().unwrap_or(Value::Null);
    request["frames"] = frames_json(episode);
    let camera = &episode.camera.world_from_camera;
    let eye = camera.translation.vector;
    let target = eye + camera.rotation * Vector3::z();
    request["camera"] = json!({
        "eye": [eye.x, eye.y, eye.z],
        "target": [target.x, target.y, target.z],
    });
    let bridge = Bridge::get()?;
    let reply = {
        let _one_at_a_time = drake_lock();
        knowdemo_ffi::json::call(
            bridge,
            "replay.static_html",
            "replay",
            "static_html",
            &request,
        )?
    };
    let html = reply
        .get("html")
        .and_then(Value::as_str)
        .ok_or_else(|| ReplayError::Reply("no `html` string".into()))?
        .to_owned();
    let frames = reply
        .get("frames")
        .and_then(Value::as_u64)
        .ok_or_else(|| ReplayError::Reply("no `frames` count".into()))? as usize;
    let duration_s = reply
        .get("duration_s")
        .and_then(Value::as_f64)
        .ok_or_else(|| ReplayError::Reply("no `duration_s`".into()))?;
    Ok(Replay {
        html,
        frames,
        duration_s,
    })
}
