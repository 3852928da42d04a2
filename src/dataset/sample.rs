//! A small synthetic Drawer Storage episode (no simulation behind it) for tests, examples and benchmarks.
//!
//! The TCP moves on a smooth path, the banana follows it between frames 1/3 and 2/3, the gripper closes in
//! between; images are small gradients that change with the frame index. Deterministic.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::episode::{
    actions_from_poses, CameraCalibration, Episode, ExecutionLabels, Frame, Intrinsics, RgbImage,
    SubtaskLabel, WristCamera, CAMERA_FRAME_ID,
};

/// How the synthetic episode closes the drawer: the two Drawer Storage modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Closure {
    /// Grasp the handle and push (`handle` / `grasped_articulation` / `handle`).
    HandleGrasp,
    /// Push the front panel (`front_panel` / `surface_push`).
    PanelPush,
}

fn label(
    subtask: &str,
    targets: &[&str],
    part: &str,
    mode: &str,
    strategy: Option<&str>,
) -> SubtaskLabel {
    SubtaskLabel {
        subtask: subtask.into(),
        target_entities: targets.iter().map(|t| (*t).to_owned()).collect(),
        contact_part: part.into(),
        interaction_mode: mode.into(),
        grasp_strategy: strategy.map(str::to_owned),
    }
}

/// The labels of a Drawer Storage episode closed by `closure`.
pub fn drawer_storage_labels(closure: Closure) -> ExecutionLabels {
    let close = match closure {
        Closure::HandleGrasp => label(
            "close",
            &["drawer_cabinet_1"],
            "handle",
            "grasped_articulation",
            Some("handle"),
        ),
        Closure::PanelPush => label(
            "close",
            &["drawer_cabinet_1"],
            "front_panel",
            "surface_push",
            None,
        ),
    };
    ExecutionLabels {
        subtasks: vec![
            label(
                "open",
                &["drawer_cabinet_1"],
                "handle",
                "grasped_articulation",
                Some("handle"),
            ),
            label(
                "insert",
                &["banana_1", "drawer_cabinet_1"],
                "body",
                "grasp_transport",
                Some("body"),
            ),
            close,
        ],
    }
}

/// A synthetic episode with `frames` frames at 10 Hz and `width` x `height` images on every frame (no images
/// if either is 0).
pub fn drawer_storage_episode(frames: usize, closure: Closure, width: u32, height: u32) -> Episode {
    let rate_hz = 10.0;
    let n = frames.max(1) as f64;
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let poses: Vec<Isometry3<f64>> = (0..frames)
        .map(|k| {
            let s = k as f64 / n;
            let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5 * s);
            Isometry3::from_parts(
                Translation3::new(0.45 + 0.1 * s, -0.1 + 0.2 * s, 0.3 - 0.1 * (s * 6.0).sin()),
                yaw * down,
            )
        })
        .collect();
    let grasping: Vec<bool> = (0..frames)
        .map(|k| k >= frames / 3 && k < 2 * frames / 3)
        .collect();
    let actions = actions_from_poses(&poses, &grasping);
    let cabinet = Isometry3::translation(0.6, 0.2, 0.0);
    let banana_start = Isometry3::translation(0.45, -0.2, 0.02);
    let mut banana = banana_start;
    let camera = CameraCalibration {
        frame_id: CAMERA_FRAME_ID.into(),
        intrinsics: Intrinsics {
            fx: 1.2 * f64::from(width.max(1)),
            fy: 1.2 * f64::from(width.max(1)),
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            width: width.max(1),
            height: height.max(1),
        },
        world_from_camera: Isometry3::from_parts(
            Translation3::new(1.2, 0.0, 0.6),
            UnitQuaternion::face_towards(&Vector3::new(-1.0, 0.0, -0.5), &Vector3::z()),
        ),
    };
    let frames: Vec<Frame> = poses
        .iter()
        .zip(&actions)
        .enumerate()
        .map(|(k, (pose, action))| {
            let s = k as f64 / n;
            let closed = grasping.get(k).copied().unwrap_or(false);
            if closed {
                banana = Isometry3::translation(
                    pose.translation.x,
                    pose.translation.y,
                    pose.translation.z - 0.05,
                );
            }
            let mut objects = BTreeMap::new();
            objects.insert("banana_1".to_owned(), banana);
            objects.insert("drawer_cabinet_1".to_owned(), cabinet);
            let image = (width > 0 && height > 0).then(|| RgbImage {
                width,
                height,
                data: (0..width * height)
                    .flat_map(|p| {
                        let (x, y) = (p % width, p / width);
                        [
                            (x * 255 / width) as u8,
                            (y * 255 / height) as u8,
                            (k * 7 % 256) as u8,
                        ]
                    })
                    .collect(),
            });
            let q = [0.1 * s, -0.3, 0.05, -2.0 + 0.2 * s, 0.0, 1.8, 0.785];
            Frame {
                time_s: k as f64 / rate_hz,
                joint_positions_rad: q,
                joint_velocities_rad_s: [
                    0.1 / (n / rate_hz),
                    0.0,
                    0.0,
                    0.2 / (n / rate_hz),
                    0.0,
                    0.0,
                    0.0,
                ],
                gripper_width_m: if closed { 0.03 } else { 0.08 },
                gripper_velocity_m_s: 0.0,
                world_from_tcp: *pose,
                world_from_objects: objects,
                // The drawer slides shut over the episode.
                scene_joint_positions: BTreeMap::from([(
                    "drawer_cabinet_1/drawer_joint".to_string(),
                    0.3 * (1.0 - k as f64 / n.max(1.0)),
                )]),
                action: *action,
                image,
                wrist_image: None,
            }
        })
        .collect();
    Episode {
        task: "put the banana in the drawer and close it".into(),
        labels: drawer_storage_labels(closure),
        knowledge: serde_json::json!({"task": "drawer_storage", "subtasks": ["open", "insert", "close"]}),
        bindings: serde_json::json!({"banana": {"entity": "banana_1"}, "drawer": {"entity": "drawer_cabinet_1", "region": "interior"}}),
        rate_hz,
        camera,
        wrist_camera: None,
        frames,
    }
}

/// `episode` with the Panda's wrist camera ([`WristCamera::panda`]) at the size of its fixed camera's
/// width and, on every frame that has an image, a wrist image: that image mirrored left to right (so the
/// two cameras' images differ). Deterministic.
pub fn with_wrist_camera(mut episode: Episode) -> Episode {
    let wrist = WristCamera::panda(episode.camera.intrinsics.width);
    let size = wrist.intrinsics.width;
    for frame in &mut episode.frames {
        frame.wrist_image = frame.image.as_ref().map(|image| {
            let (w, h) = (image.width as usize, image.height as usize);
            let data = (0..size as usize * size as usize)
                .flat_map(|p| {
                    let (x, y) = (p % size as usize, p / size as usize);
                    let (sx, sy) = (w.saturating_sub(1 + x % w.max(1)), y % h.max(1));
                    let at = 3 * (sy * w + sx);
                    [0, 1, 2].map(|c| image.data.get(at + c).copied().unwrap_or(0))
                })
                .collect();
            RgbImage {
                width: size,
                height: size,
                data,
            }
        });
    }
    episode.wrist_camera = Some(wrist);
    episode
}
