//! The LeRobot export: per frame `observation.state` (7 joints + gripper width, with names),
//! `observation.environment_state` (the poses of the objects the episodes record, [`environment_objects`];
//! zeros for an object absent from an episode's layout),
//! `action` ([`ActionKind`]), `observation.images.front` when the episodes have images (and
//! `observation.images.wrist` when they have the wrist camera's), the task string (the
//! knowledge's instruction) and the labels `subtask_index` (into the dataset's subtask ids, in order of
//! first appearance), `mode_index` (into the dataset's execution mode ids, sorted) and `verified`.

use std::collections::BTreeSet;
use std::path::Path;

use serde_json::json;

use super::arrays::{self, ActionKind};
use super::{Buffer, Column, ExportError, ExportSummary, FIXED_CAMERA, WRIST_CAMERA};
use crate::backend::Backend;

/// The LeRobot format versions `--format` takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LeRobotFormat {
    /// `v3.0`: what lerobot >= 0.4 reads.
    #[value(name = "v3.0")]
    V30,
    /// `v2.1`: what lerobot 0.3 and openpi's pinned lerobot read.
    #[value(name = "v2.1")]
    V21,
}

impl LeRobotFormat {
    /// The codebase version string.
    pub fn as_str(self) -> &'static str {
        match self {
            LeRobotFormat::V30 => "v3.0",
            LeRobotFormat::V21 => "v2.1",
        }
    }
}

/// Label columns every frame carries (no `observation.`/`action` prefix: not policy inputs).
pub const LABELS: [&str; 3] = ["subtask_index", "mode_index", "verified"];
/// `robot_type` in `info.json`.
pub const ROBOT_TYPE: &str = "panda";

/// The feature of the object poses.
pub const ENVIRONMENT_STATE: &str = "observation.environment_state";

/// The objects and joints of `observation.environment_state`: every object an episode of `entries`
/// records a pose of (the scene's movable entities that some layout holds), sorted by id, and every
/// articulated joint an episode records (`<entity>/<joint>`), sorted. Reads the episodes without decoding
/// their images.
pub fn environment_objects(
    dir: &Path,
    entries: &[crate::dataset::EpisodeEntry],
) -> Result<(Vec<String>, Vec<String>), ExportError> {
    let mut ids = BTreeSet::new();
    let mut joints = BTreeSet::new();
    for entry in entries {
        let (episode, _) = crate::dataset::read_episode_stored_images(&dir.join(&entry.file))?;
        for frame in &episode.frames {
            ids.extend(frame.world_from_objects.keys().cloned());
            joints.extend(frame.scene_joint_positions.keys().cloned());
        }
    }
    Ok((ids.into_iter().collect(), joints.into_iter().collect()))
}

/// Exports the dataset in `dir` to the LeRobot folder `out`.
pub fn export(
    backend: &Backend,
    dir: &Path,
    out: &Path,
    format: LeRobotFormat,
    action: ActionKind,
) -> Result<ExportSummary, ExportError> {
    let entries = super::entries(dir)?;
    let mut subtasks: Vec<String> = Vec::new();
    for entry in &entries {
        for label in &entry.labels.subtasks {
            if !subtasks.contains(&label.subtask) {
                subtasks.push(label.subtask.clone());
            }
        }
    }
    let modes: Vec<String> = entries
        .iter()
        .map(|e| e.mode.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    // The first episode says the rate and whether there are images (the writer checks the others).
    let first_path = dir.join(&entries[0].file);
    let first = crate::dataset::read_summary(&first_path)?;
    let fps = super::fps(&first_path, first.rate_hz)?;
    let cameras = super::cameras_of(&first);
    let (objects, joints) = environment_objects(dir, &entries)?;
    let dataset = json!({
        "fps": fps,
        "robot_type": ROBOT_TYPE,
        "state_names": arrays::state_names(),
        "action_names": action.names(),
        "environment_state_names": arrays::environment_state_names(&objects, &joints),
        "cameras": cameras,
        "labels": LABELS,
        "subtasks": subtasks,
    });
    let writer = super::open(backend, "lerobot", out, &dataset, format.as_str())?;
    let (path, frames) = super::stream(dir, &entries, fps, writer, |_, path, mut episode| {
        let t = episode.frames.len();
        let ends = arrays::subtask_ends(&episode).map_err(|e| ExportError::Episode {
            path: path.to_path_buf(),
            reason: format!("subtask boundaries: {e}"),
        })?;
        let subtask_of: Vec<i64> = episode
            .labels
            .subtasks
            .iter()
            .map(|s| subtasks.iter().position(|n| *n == s.subtask).unwrap_or(0) as i64)
            .collect();
        let subtask_index: Vec<i64> = arrays::subtask_positions(t, &ends)
            .into_iter()
            .map(|p| subtask_of.get(p).copied().unwrap_or(0))
            .collect();
        let environment = arrays::environment_state(&episode, &objects, &joints);
        let mode = episode.mode().id();
        let mode_index = modes.iter().position(|m| *m == mode).unwrap_or(0) as i64;
        let width = action.names().len();
        let mut columns = vec![
            Column::new(
                "observation.state",
                vec![t, 8],
                Buffer::F32(arrays::state(&episode)),
            ),
            Column::new(
                ENVIRONMENT_STATE,
                vec![t, 7 * objects.len() + joints.len()],
                Buffer::F32(environment),
            ),
            Column::new(
                "action",
                vec![t, width],
                Buffer::F32(arrays::action(&episode, action)),
            ),
            Column::new("subtask_index", vec![t], Buffer::I64(subtask_index)),
            Column::new("mode_index", vec![t], Buffer::I64(vec![mode_index; t])),
            Column::new("verified", vec![t], Buffer::Bool(vec![true; t])),
        ];
        for camera in [FIXED_CAMERA, WRIST_CAMERA] {
            let expected = cameras.contains(&camera);
            match super::take_images(path, &mut episode, camera)? {
                Some((shape, data)) if expected => columns.push(Column::new(
                    format!("observation.images.{camera}"),
                    shape,
                    Buffer::U8(data),
                )),
                None if !expected => {}
                _ => {
                    return Err(ExportError::Episode {
                        path: path.to_path_buf(),
                        reason: format!("images of the {camera} camera on some episodes only"),
                    })
                }
            }
        }
        Ok((json!({"task": episode.task}), columns))
    })?;
    Ok(ExportSummary {
        out: path,
        target: "lerobot".into(),
        format: format.as_str().into(),
        episodes: entries.len(),
        frames,
        fps,
    })
}
