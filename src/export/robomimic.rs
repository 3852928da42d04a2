//! The robomimic export: one HDF5 file with `data/demo_N/{obs/*, actions, states, rewards, dones}` and
//! MimicGen's `datagen_info` (eef_pose, target_pose, gripper_action, object_poses, subtask_term_signals).
//!
//! Per frame, world (= robot base) frame, metres and radians:
//! - `obs/robot0_joint_pos` `[7]`, `obs/robot0_gripper_qpos` `[2]` (each finger's opening, half the width,
//!   with robosuite's signs), `obs/robot0_eef_pos` `[3]`, `obs/robot0_eef_quat` `[4]` (x, y, z, w),
//!   `obs/object` `[7 n]` (per task object, sorted by id: position and x, y, z, w quaternion; the task
//!   objects are the labels' target entities with a recorded pose, the same in every demo),
//!   `obs/front_image` `[H, W, 3]` uint8 when the episodes have images, `obs/wrist_image` when they have
//!   the wrist camera's (`env_kwargs` then list `cameras` and the wrist image's size);
//! - `actions` `[7]`: the TCP pose increment to the next frame (translation, rotation vector) and the
//!   gripper command as robosuite's -1 (open) / 1 (close);
//! - `states` `[8 + 7 n]`: joint positions, gripper width, then `obs/object`;
//! - `rewards` 1 on the last frame (every episode is verified), else 0; `dones` the same;
//! - `datagen_info`: `eef_pose` and `target_pose` (the next frame's TCP pose) as 4x4 matrices,
//!   `gripper_action` `[1]`, `object_poses/<task object>` 4x4, `subtask_term_signals/<subtask>` 0 until the
//!   subtask's last frame ([`arrays::subtask_ends`]), then 1.
//!
//! Every tenth demo (`demo_9`, `demo_19`, ...) is in `mask/valid`, the others in `mask/train`.

use std::path::Path;

use serde_json::json;

use super::arrays;
use super::{Buffer, Column, ExportError, ExportSummary, FIXED_CAMERA, WRIST_CAMERA};
use crate::backend::Backend;
use crate::dataset::Episode;

/// robomimic's `env_args.type` for knowdemo data: no robomimic environment type (1-3) replays it.
pub const ENV_TYPE: u32 = 4;
/// MimicGen's env interface type in `datagen_info`'s attributes.
pub const ENV_INTERFACE_TYPE: &str = "knowdemo";

/// Exports the dataset in `dir` to the HDF5 file `out`.
pub fn export(backend: &Backend, dir: &Path, out: &Path) -> Result<ExportSummary, ExportError> {
    let entries = super::entries(dir)?;
    let first_path = dir.join(&entries[0].file);
    let first = crate::dataset::read_summary(&first_path)?;
    let fps = super::fps(&first_path, first.rate_hz)?;
    let head = crate::dataset::read_episode(&first_path)?;
    let task = head
        .knowledge
        .get("task")
        .and_then(serde_json::Value::as_str)
        .unwrap_or("knowdemo")
        .to_owned();
    let k = head.camera.intrinsics;
    let cameras = super::cameras_of(&first);
    let mut dataset = json!({
        "env_args": {
            "env_name": task,
            "type": ENV_TYPE,
            "env_kwargs": {
                "fps": fps,
                "simulator": "drake",
                "robot": "panda",
                "camera": FIXED_CAMERA,
                "image_width": k.width,
                "image_height": k.height,
            },
        },
        "env_interface_name": format!("Knowdemo_{task}"),
        "env_interface_type": ENV_INTERFACE_TYPE,
    });
    // With the wrist camera the env kwargs list the cameras and the wrist image's size too.
    if let (Some(wrist), true) = (&head.wrist_camera, cameras.contains(&WRIST_CAMERA)) {
        let kwargs = &mut dataset["env_args"]["env_kwargs"];
        kwargs["cameras"] = json!(cameras);
        kwargs["wrist_image_width"] = json!(wrist.intrinsics.width);
        kwargs["wrist_image_height"] = json!(wrist.intrinsics.height);
    }
    // The task's objects: every target entity of the labels that the first episode records a pose of.
    let first_objects = head
        .frames
        .first()
        .map(|f| f.world_from_objects.keys().cloned().collect::<Vec<_>>())
        .unwrap_or_default();
    let objects: Vec<String> = entries
        .iter()
        .flat_map(|e| e.labels.target_entities())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter(|id| first_objects.contains(id))
        .collect();
    drop(head);
    let writer = super::open(backend, "robomimic", out, &dataset, "")?;
    let (path, frames) = super::stream(dir, &entries, fps, writer, |i, path, mut episode| {
        let ends = arrays::subtask_ends(&episode).map_err(|e| ExportError::Episode {
            path: path.to_path_buf(),
            reason: format!("subtask boundaries: {e}"),
        })?;
        if let Some(missing) = episode.frames.first().and_then(|f| {
            objects
                .iter()
                .find(|id| !f.world_from_objects.contains_key(*id))
        }) {
            return Err(ExportError::Episode {
                path: path.to_path_buf(),
                reason: format!("no pose of the task object `{missing}`"),
            });
        }
        let mut images = Vec::new();
        for camera in [FIXED_CAMERA, WRIST_CAMERA] {
            let taken = super::take_images(path, &mut episode, camera)?;
            if taken.is_some() != cameras.contains(&camera) {
                return Err(ExportError::Episode {
                    path: path.to_path_buf(),
                    reason: format!("images of the {camera} camera on some episodes only"),
                });
            }
            images.extend(taken.map(|image| (camera, image)));
        }
        let mut columns = demo_columns(&episode, &objects, &ends);
        for (camera, (shape, data)) in images {
            columns.push(Column::new(
                format!("obs/{camera}_image"),
                shape,
                Buffer::U8(data),
            ));
        }
        let split = if i % 10 == 9 { "valid" } else { "train" };
        Ok((json!({"split": split}), columns))
    })?;
    Ok(ExportSummary {
        out: path,
        target: "robomimic".into(),
        format: "hdf5".into(),
        episodes: entries.len(),
        frames,
        fps,
    })
}

/// Every column of one demo but the images (see the module documentation): `ids` are the task objects,
/// `ends` the subtasks' last frames.
fn demo_columns(episode: &Episode, ids: &[String], ends: &[usize]) -> Vec<Column> {
    let frames = &episode.frames;
    let t = frames.len();
    let n = ids.len();
    let mut joints = Vec::with_capacity(t * 7);
    let mut fingers = Vec::with_capacity(t * 2);
    let mut eef_pos = Vec::with_capacity(t * 3);
    let mut eef_quat = Vec::with_capacity(t * 4);
    let mut objects = Vec::with_capacity(t * 7 * n);
    let mut actions = Vec::with_capacity(t * 7);
    let mut states = Vec::with_capacity(t * (8 + 7 * n));
    let mut eef_pose = Vec::with_capacity(t * 16);
    let mut target_pose = Vec::with_capacity(t * 16);
    let mut gripper = Vec::with_capacity(t);
    let mut object_poses: Vec<Vec<f64>> = vec![Vec::with_capacity(t * 16); n];
    for (k, frame) in frames.iter().enumerate() {
        joints.extend_from_slice(&frame.joint_positions_rad);
        let half = frame.gripper_width_m / 2.0;
        fingers.extend_from_slice(&[half, -half]);
        let tcp = arrays::pos_quat_xyzw(&frame.world_from_tcp);
        eef_pos.extend_from_slice(&tcp[..3]);
        eef_quat.extend_from_slice(&tcp[3..]);
        let mut flat_objects = Vec::with_capacity(7 * n);
        for (j, id) in ids.iter().enumerate() {
            let pose = frame
                .world_from_objects
                .get(id)
                .copied()
                .unwrap_or_default();
            flat_objects.extend_from_slice(&arrays::pos_quat_xyzw(&pose));
            if let Some(track) = object_poses.get_mut(j) {
                track.extend_from_slice(&arrays::homogeneous(&pose));
            }
        }
        let a = &frame.action;
        let sign = arrays::gripper_sign(a.gripper_close);
        actions.extend(a.translation_m.iter().chain(a.rotation_vector_rad.iter()));
        actions.push(sign);
        states.extend_from_slice(&frame.joint_positions_rad);
        states.push(frame.gripper_width_m);
        states.extend_from_slice(&flat_objects);
        objects.extend_from_slice(&flat_objects);
        eef_pose.extend_from_slice(&arrays::homogeneous(&frame.world_from_tcp));
        let next = frames.get(k + 1).unwrap_or(frame);
        target_pose.extend_from_slice(&arrays::homogeneous(&next.world_from_tcp));
        gripper.push(sign);
    }
    let last: Vec<f64> = (0..t).map(|k| f64::from(u8::from(k + 1 == t))).collect();
    let dones: Vec<i64> = (0..t).map(|k| i64::from(k + 1 == t)).collect();
    let mut columns = vec![
        Column::new("obs/robot0_joint_pos", vec![t, 7], Buffer::F64(joints)),
        Column::new("obs/robot0_gripper_qpos", vec![t, 2], Buffer::F64(fingers)),
        Column::new("obs/robot0_eef_pos", vec![t, 3], Buffer::F64(eef_pos)),
        Column::new("obs/robot0_eef_quat", vec![t, 4], Buffer::F64(eef_quat)),
        Column::new("actions", vec![t, 7], Buffer::F64(actions)),
        Column::new("states", vec![t, 8 + 7 * n], Buffer::F64(states)),
        Column::new("rewards", vec![t], Buffer::F64(last)),
        Column::new("dones", vec![t], Buffer::I64(dones)),
        Column::new(
            "datagen_info/eef_pose",
            vec![t, 4, 4],
            Buffer::F64(eef_pose),
        ),
        Column::new(
            "datagen_info/target_pose",
            vec![t, 4, 4],
            Buffer::F64(target_pose),
        ),
        Column::new(
            "datagen_info/gripper_action",
            vec![t, 1],
            Buffer::F64(gripper),
        ),
    ];
    if n > 0 {
        columns.push(Column::new(
            "obs/object",
            vec![t, 7 * n],
            Buffer::F64(objects),
        ));
    }
    for (id, track) in ids.iter().zip(object_poses) {
        columns.push(Column::new(
            format!("datagen_info/object_poses/{id}"),
            vec![t, 4, 4],
            Buffer::F64(track),
        ));
    }
    for (label, &end) in episode.labels.subtasks.iter().zip(ends) {
        columns.push(Column::new(
            format!("datagen_info/subtask_term_signals/{}", label.subtask),
            vec![t],
            Buffer::I64(arrays::term_signal(t, end)),
        ));
    }
    columns
}
