//! The demonstration record: one verified rollout as plain serde data.
//!
//! An [`Episode`] holds what the paper's dataset `D_R` keeps per demonstration: the shared task instruction,
//! the verified [`ExecutionLabels`], the knowledge and bindings it was generated from (as JSON values, so this
//! module does not depend on their Rust types), the fixed camera's calibration, optionally the wrist camera's
//! mount ([`WristCamera`]) and the per-frame streams at the dataset rate ([`Frame`]).
//!
//! Frames: every pose is `world_from_<thing>` with the world frame `W` = the robot base `panda_link0`; metres,
//! radians, seconds. The camera frame follows the optical convention (+x right in the image, +y down, +z
//! into the scene), as Foxglove's `CameraCalibration` expects.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Frame id of the end-effector (tool centre point) frame.
pub const TCP_FRAME_ID: &str = crate::robot::TCP_FRAME;
/// Frame id of the world (= robot base) frame.
pub const WORLD_FRAME_ID: &str = "world";
/// Default frame id of the task's fixed camera (optical convention).
pub const CAMERA_FRAME_ID: &str = "camera";
/// Frame id of the wrist camera on the Panda's hand (optical convention); also its camera name
/// (`--cameras front,wrist`) and its feature name in the exports.
pub const WRIST_FRAME_ID: &str = "wrist";
/// Names of the arm joints, in the order of [`Frame::joint_positions_rad`].
pub const ARM_JOINT_NAMES: [&str; 7] = crate::robot::JOINT_NAMES;
/// Name under which the gripper width (distance between the fingers, metres) is recorded as a joint.
pub const GRIPPER_JOINT_NAME: &str = "panda_gripper_width";

/// One verified demonstration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The shared natural-language task instruction (the same for every episode of a task).
    pub task: String,
    /// Verified execution labels.
    pub labels: ExecutionLabels,
    /// The knowledge `K` the episode was generated from (the task's `knowledge.json` value).
    pub knowledge: serde_json::Value,
    /// The bindings `beta(r) = (entity, region)` used for this episode, as JSON.
    pub bindings: serde_json::Value,
    /// Dataset rate (frames per second); frame times are about `1 / rate_hz` apart.
    pub rate_hz: f64,
    /// The task's fixed camera. Every frame's image (if any) comes from it.
    pub camera: CameraCalibration,
    /// The camera on the Panda's hand, when the episode records it. Every frame's wrist image (if any)
    /// comes from it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist_camera: Option<WristCamera>,
    /// Per-frame streams, in time order.
    pub frames: Vec<Frame>,
}

/// The execution labels of one episode: per subtask, in execution order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExecutionLabels {
    /// One label per executed subtask, in the order they were executed (this order *is* the subtask order).
    pub subtasks: Vec<SubtaskLabel>,
}

/// How one subtask was executed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SubtaskLabel {
    /// Subtask id as in the knowledge (e.g. `open`, `insert`, `close`).
    pub subtask: String,
    /// Scene entity ids the subtask acts on; the first one is the contacted entity (e.g. `["drawer_cabinet_1"]`,
    /// `["banana_1", "plate_2"]`). Not part of the execution mode.
    pub target_entities: Vec<String>,
    /// The contacted part (e.g. `handle`, `front_panel`, `body`, `rim`).
    pub contact_part: String,
    /// Interaction mode: `grasp_transport`, `place_release`, `grasped_articulation` or `surface_push`.
    pub interaction_mode: String,
    /// Grasp strategy (`rim`, `body`, `handle`); `None` for modes without a grasp (`surface_push`).
    pub grasp_strategy: Option<String>,
}

/// An execution mode: a contact strategy plus a subtask order. Contact positions and target choices (which
/// plate) are not part of it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ExecutionMode {
    /// The contact strategy: per subtask (sorted by subtask id, so it does not depend on the order)
    /// `subtask:part:mode[:strategy]`, joined by `,`.
    pub contact_strategy: String,
    /// Subtask ids in execution order.
    pub subtask_order: Vec<String>,
}

impl ExecutionMode {
    /// The stable string id: `<contact_strategy>|<subtask>><subtask>...`, e.g.
    /// `close:handle:grasped_articulation:handle,open:handle:grasped_articulation:handle|open>close`.
    pub fn id(&self) -> String {
        format!("{}|{}", self.contact_strategy, self.subtask_order.join(">"))
    }
}

impl std::fmt::Display for ExecutionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.id())
    }
}

impl ExecutionLabels {
    /// The execution mode these labels describe (see [`ExecutionMode`]).
    pub fn mode(&self) -> ExecutionMode {
        let mut contacts: Vec<String> = self
            .subtasks
            .iter()
            .map(|s| {
                let mut token = format!("{}:{}:{}", s.subtask, s.contact_part, s.interaction_mode);
                if let Some(strategy) = &s.grasp_strategy {
                    token.push(':');
                    token.push_str(strategy);
                }
                token
            })
            .collect();
        contacts.sort();
        ExecutionMode {
            contact_strategy: contacts.join(","),
            subtask_order: self.subtasks.iter().map(|s| s.subtask.clone()).collect(),
        }
    }

    /// All target entities over all subtasks, sorted and deduplicated.
    pub fn target_entities(&self) -> Vec<String> {
        let mut all: Vec<String> = self
            .subtasks
            .iter()
            .flat_map(|s| s.target_entities.iter().cloned())
            .collect();
        all.sort();
        all.dedup();
        all
    }
}

/// Pinhole intrinsics of an undistorted image, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// The task's fixed camera: intrinsics and pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraCalibration {
    /// Frame id of the camera's optical frame (default [`CAMERA_FRAME_ID`]).
    pub frame_id: String,
    /// Pinhole intrinsics (no distortion: rendered images).
    pub intrinsics: Intrinsics,
    /// Pose of the optical frame (+x right, +y down, +z forward) in the world frame.
    pub world_from_camera: Isometry3<f64>,
}

impl CameraCalibration {
    /// The calibration of a scene's fixed camera (same optical convention). The frame id is the camera's
    /// name, or [`CAMERA_FRAME_ID`] if it has none.
    pub fn from_scene_camera(camera: &crate::scene::Camera) -> Self {
        let frame_id = if camera.name.is_empty() {
            CAMERA_FRAME_ID.to_owned()
        } else {
            camera.name.clone()
        };
        Self {
            frame_id,
            intrinsics: Intrinsics {
                fx: camera.fx,
                fy: camera.fy,
                cx: camera.cx,
                cy: camera.cy,
                width: camera.width,
                height: camera.height,
            },
            world_from_camera: camera.world_from_camera,
        }
    }
}

/// A camera mounted on the Panda's hand: fixed relative to the TCP frame, so it moves with the hand. Its
/// pose at a frame is `world_from_tcp * tcp_from_camera`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WristCamera {
    /// Frame id of the camera's optical frame ([`WRIST_FRAME_ID`]).
    pub frame_id: String,
    /// Pinhole intrinsics (no distortion: rendered images).
    pub intrinsics: Intrinsics,
    /// Pose of the optical frame (+x right, +y down, +z forward) in the TCP frame `panda_hand_tcp`.
    pub tcp_from_camera: Isometry3<f64>,
}

impl WristCamera {
    /// The Panda's wrist camera ([`crate::robot::tcp_from_wrist_camera`]) at `size` x `size` pixels: the
    /// field of view [`crate::robot::WRIST_CAMERA_FOV_RAD`] across the image, the principal point
    /// centred.
    pub fn panda(size: u32) -> Self {
        let half = f64::from(size) / 2.0;
        let focal = half / (crate::robot::WRIST_CAMERA_FOV_RAD / 2.0).tan();
        Self {
            frame_id: WRIST_FRAME_ID.to_owned(),
            intrinsics: Intrinsics {
                fx: focal,
                fy: focal,
                cx: half,
                cy: half,
                width: size,
                height: size,
            },
            tcp_from_camera: crate::robot::tcp_from_wrist_camera(),
        }
    }

    /// The camera's pose in the world at a TCP pose.
    pub fn world_from_camera(&self, world_from_tcp: &Isometry3<f64>) -> Isometry3<f64> {
        world_from_tcp * self.tcp_from_camera
    }

    /// The calibration of the camera at a TCP pose (as a fixed camera there).
    pub fn calibration_at(&self, world_from_tcp: &Isometry3<f64>) -> CameraCalibration {
        CameraCalibration {
            frame_id: self.frame_id.clone(),
            intrinsics: self.intrinsics,
            world_from_camera: self.world_from_camera(world_from_tcp),
        }
    }
}

/// An 8-bit RGB image, rows top to bottom, 3 bytes per pixel, no padding.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes, `rgb8`.
    pub data: Vec<u8>,
}

/// The action taken at a frame: the end-effector pose increment from this frame's pose to the next frame's,
/// and the gripper command. For the last frame the increment is zero.
///
/// With `world_from_tcp[k]` = (R_k, p_k): `translation_m = p_{k+1} - p_k` and
/// `rotation_vector_rad = log(R_{k+1} R_k^T)` (axis times angle), both in the base (= world) frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// Position increment of the TCP, world frame, metres.
    pub translation_m: Vector3<f64>,
    /// Orientation increment of the TCP as a rotation vector, world frame, radians.
    pub rotation_vector_rad: Vector3<f64>,
    /// Binary gripper command: `true` = close (grasp), `false` = open. Recorded as 1 / 0.
    pub gripper_close: bool,
}

/// One frame of the per-frame streams.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Time since the start of the episode, seconds.
    pub time_s: f64,
    /// Arm joint positions (`panda_joint1..7`), radians.
    pub joint_positions_rad: [f64; 7],
    /// Arm joint velocities, rad/s.
    pub joint_velocities_rad_s: [f64; 7],
    /// Gripper width (distance between the fingers), metres, 0 to [`crate::robot::GRIPPER_MAX_WIDTH_M`].
    pub gripper_width_m: f64,
    /// Rate of change of the gripper width, m/s.
    pub gripper_velocity_m_s: f64,
    /// End-effector pose: the TCP frame `panda_hand_tcp` in the world frame.
    pub world_from_tcp: Isometry3<f64>,
    /// Object poses by scene entity id. Every frame of an episode holds the same entity ids.
    pub world_from_objects: BTreeMap<String, Isometry3<f64>>,
    /// Positions of the scene's articulated joints (a drawer's slide in metres, a door's hinge in radians)
    /// by `<entity id>/<joint name>`. Every frame of an episode holds the same names; empty for a scene
    /// without articulated joints.
    pub scene_joint_positions: BTreeMap<String, f64>,
    /// The action taken at this frame (see [`Action`]).
    pub action: Action,
    /// The fixed camera's RGB image at this frame, if rendered.
    pub image: Option<RgbImage>,
    /// The wrist camera's RGB image at this frame, if the episode records that camera and it was rendered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist_image: Option<RgbImage>,
}

/// Computes the actions of a pose sequence: the increment from each pose to the next (zero after the last),
/// with the gripper command of the same frame. `gripper_close` must be as long as `world_from_tcp`; extra or
/// missing commands are treated as open.
pub fn actions_from_poses(
    world_from_tcp: &[Isometry3<f64>],
    gripper_close: &[bool],
) -> Vec<Action> {
    world_from_tcp
        .iter()
        .enumerate()
        .map(|(k, current)| {
            let gripper_close = gripper_close.get(k).copied().unwrap_or(false);
            let Some(next) = world_from_tcp.get(k + 1) else {
                return Action {
                    translation_m: Vector3::zeros(),
                    rotation_vector_rad: Vector3::zeros(),
                    gripper_close,
                };
            };
            let delta: UnitQuaternion<f64> = next.rotation * current.rotation.inverse();
            Action {
                translation_m: next.translation.vector - current.translation.vector,
                rotation_vector_rad: delta.scaled_axis(),
                gripper_close,
            }
        })
        .collect()
}

/// A problem with an episode, located by its JSON path (e.g. `frames[3].image.data`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issue {
    /// JSON path of the offending field.
    pub path: String,
    /// What is wrong.
    pub reason: String,
}

impl std::fmt::Display for Issue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.reason)
    }
}

fn finite_pose(pose: &Isometry3<f64>) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite())
        && pose.rotation.coords.iter().all(|v| v.is_finite())
}

/// The header of an episode: everything but the frames. The streaming writer takes it first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeHeader {
    /// See [`Episode::task`].
    pub task: String,
    /// See [`Episode::labels`].
    pub labels: ExecutionLabels,
    /// See [`Episode::knowledge`].
    pub knowledge: serde_json::Value,
    /// See [`Episode::bindings`].
    pub bindings: serde_json::Value,
    /// See [`Episode::rate_hz`].
    pub rate_hz: f64,
    /// See [`Episode::camera`].
    pub camera: CameraCalibration,
    /// See [`Episode::wrist_camera`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist_camera: Option<WristCamera>,
}

impl EpisodeHeader {
    /// Every problem with the header (task, labels, rate, camera), at once.
    pub fn issues(&self) -> Vec<Issue> {
        let mut issues = Vec::new();
        let mut push = |path: String, reason: &str| {
            issues.push(Issue {
                path,
                reason: reason.to_owned(),
            })
        };
        if self.task.trim().is_empty() {
            push("task".into(), "the task instruction is empty");
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            push("rate_hz".into(), "must be a positive number");
        }
        if self.labels.subtasks.is_empty() {
            push("labels.subtasks".into(), "no subtask labels");
        }
        let mut seen = std::collections::BTreeSet::new();
        for (i, s) in self.labels.subtasks.iter().enumerate() {
            let at = |field: &str| format!("labels.subtasks[{i}].{field}");
            if s.subtask.is_empty() {
                push(at("subtask"), "empty subtask id");
            } else if !seen.insert(s.subtask.as_str()) {
                push(at("subtask"), "subtask id appears twice");
            }
            for (field, value) in [
                ("subtask", &s.subtask),
                ("contact_part", &s.contact_part),
                ("interaction_mode", &s.interaction_mode),
            ] {
                if value.contains([':', ',', '|', '>']) {
                    push(
                        at(field),
                        "must not contain ':', ',', '|' or '>' (used in mode ids)",
                    );
                }
            }
            if s.contact_part.is_empty() {
                push(at("contact_part"), "empty contact part");
            }
            if s.interaction_mode.is_empty() {
                push(at("interaction_mode"), "empty interaction mode");
            }
            if let Some(strategy) = &s.grasp_strategy {
                if strategy.is_empty() || strategy.contains([':', ',', '|', '>']) {
                    push(
                        at("grasp_strategy"),
                        "empty or contains ':', ',', '|' or '>'",
                    );
                }
            }
            if s.target_entities.is_empty() {
                push(at("target_entities"), "no target entity");
            }
        }
        let camera = &self.camera;
        if camera.frame_id.is_empty()
            || camera.frame_id == WORLD_FRAME_ID
            || camera.frame_id == TCP_FRAME_ID
        {
            push(
                "camera.frame_id".into(),
                "must be non-empty and not `world` or `panda_hand_tcp`",
            );
        }
        let k = &camera.intrinsics;
        if ![k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) || k.fx <= 0.0 || k.fy <= 0.0 {
            push(
                "camera.intrinsics".into(),
                "fx, fy must be positive and cx, cy finite",
            );
        }
        if k.width == 0 || k.height == 0 {
            push(
                "camera.intrinsics".into(),
                "width and height must be positive",
            );
        }
        if !finite_pose(&camera.world_from_camera) {
            push("camera.world_from_camera".into(), "not finite");
        }
        if let Some(wrist) = &self.wrist_camera {
            if wrist.frame_id.is_empty()
                || [WORLD_FRAME_ID, TCP_FRAME_ID, camera.frame_id.as_str()]
                    .contains(&wrist.frame_id.as_str())
            {
                push(
                    "wrist_camera.frame_id".into(),
                    "must be non-empty and not `world`, `panda_hand_tcp` or the fixed camera's",
                );
            }
            let k = &wrist.intrinsics;
            if ![k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) || k.fx <= 0.0 || k.fy <= 0.0
            {
                push(
                    "wrist_camera.intrinsics".into(),
                    "fx, fy must be positive and cx, cy finite",
                );
            }
            if k.width == 0 || k.height == 0 {
                push(
                    "wrist_camera.intrinsics".into(),
                    "width and height must be positive",
                );
            }
            if !finite_pose(&wrist.tcp_from_camera) {
                push("wrist_camera.tcp_from_camera".into(), "not finite");
            }
        }
        issues
    }
}

impl Episode {
    /// Splits off the header (a copy of everything but the frames).
    pub fn header(&self) -> EpisodeHeader {
        EpisodeHeader {
            task: self.task.clone(),
            labels: self.labels.clone(),
            knowledge: self.knowledge.clone(),
            bindings: self.bindings.clone(),
            rate_hz: self.rate_hz,
            camera: self.camera.clone(),
            wrist_camera: self.wrist_camera.clone(),
        }
    }

    /// The execution mode of this episode.
    pub fn mode(&self) -> ExecutionMode {
        self.labels.mode()
    }

    /// Duration: the last frame's time minus the first's, seconds (0 for fewer than two frames).
    pub fn duration_s(&self) -> f64 {
        match (self.frames.first(), self.frames.last()) {
            (Some(first), Some(last)) => last.time_s - first.time_s,
            _ => 0.0,
        }
    }

    /// Every problem with the episode, at once (empty = valid).
    pub fn issues(&self) -> Vec<Issue> {
        let header = self.header();
        let mut issues = header.issues();
        if self.frames.is_empty() {
            issues.push(Issue {
                path: "frames".into(),
                reason: "no frames".into(),
            });
        }
        let mut previous: Option<&Frame> = None;
        for (i, frame) in self.frames.iter().enumerate() {
            issues.extend(frame_issues(&header, i, frame, previous));
            previous = Some(frame);
        }
        issues
    }
}

/// Problems with frame `index`, given the header and the previous frame (time order, same entity ids).
pub(crate) fn frame_issues(
    header: &EpisodeHeader,
    index: usize,
    frame: &Frame,
    previous: Option<&Frame>,
) -> Vec<Issue> {
    let mut issues = Vec::new();
    let mut push = |field: &str, reason: String| {
        issues.push(Issue {
            path: format!("frames[{index}].{field}"),
            reason,
        });
    };
    if !(frame.time_s.is_finite() && frame.time_s >= 0.0) {
        push(
            "time_s",
            "must be a finite, non-negative number of seconds".into(),
        );
    }
    if let Some(prev) = previous {
        if (frame.time_s * 1e9).round() <= (prev.time_s * 1e9).round() {
            push(
                "time_s",
                format!(
                    "not at least 1 ns after the previous frame's {} s",
                    prev.time_s
                ),
            );
        }
        if !frame
            .world_from_objects
            .keys()
            .eq(prev.world_from_objects.keys())
        {
            push(
                "world_from_objects",
                "entity ids differ from the previous frame's".into(),
            );
        }
        if !frame
            .scene_joint_positions
            .keys()
            .eq(prev.scene_joint_positions.keys())
        {
            push(
                "scene_joint_positions",
                "joint names differ from the previous frame's".into(),
            );
        }
    }
    for (name, q) in &frame.scene_joint_positions {
        if !name
            .split_once('/')
            .is_some_and(|(e, j)| !e.is_empty() && !j.is_empty())
        {
            push(
                "scene_joint_positions",
                format!("joint `{name}` is not named <entity>/<joint>"),
            );
        } else if !q.is_finite() {
            push(
                &format!("scene_joint_positions.{name}"),
                "not finite".into(),
            );
        }
    }
    if !frame.joint_positions_rad.iter().all(|v| v.is_finite()) {
        push("joint_positions_rad", "not finite".into());
    }
    if !frame.joint_velocities_rad_s.iter().all(|v| v.is_finite()) {
        push("joint_velocities_rad_s", "not finite".into());
    }
    if !(frame.gripper_width_m.is_finite() && frame.gripper_velocity_m_s.is_finite()) {
        push(
            "gripper_width_m",
            "gripper width or velocity not finite".into(),
        );
    }
    if !finite_pose(&frame.world_from_tcp) {
        push("world_from_tcp", "not finite".into());
    }
    for (id, pose) in &frame.world_from_objects {
        if id.is_empty()
            || id == WORLD_FRAME_ID
            || id == TCP_FRAME_ID
            || *id == header.camera.frame_id
            || header
                .wrist_camera
                .as_ref()
                .is_some_and(|w| *id == w.frame_id)
        {
            push(
                "world_from_objects",
                format!("entity id `{id}` is empty or a reserved frame id"),
            );
        } else if !finite_pose(pose) {
            push(&format!("world_from_objects.{id}"), "not finite".into());
        }
    }
    let a = &frame.action;
    if !(a.translation_m.iter().all(|v| v.is_finite())
        && a.rotation_vector_rad.iter().all(|v| v.is_finite()))
    {
        push("action", "not finite".into());
    }
    if let Some(image) = &frame.image {
        image_issues("image", image, &header.camera.intrinsics, &mut push);
    }
    if let Some(image) = &frame.wrist_image {
        match &header.wrist_camera {
            Some(wrist) => image_issues("wrist_image", image, &wrist.intrinsics, &mut push),
            None => push(
                "wrist_image",
                "a wrist image in an episode without a wrist camera".into(),
            ),
        }
    }
    issues
}

/// The problems of an image of a camera with intrinsics `k` at field `field`: its size, its byte count.
fn image_issues(
    field: &str,
    image: &RgbImage,
    k: &Intrinsics,
    push: &mut impl FnMut(&str, String),
) {
    if image.width != k.width || image.height != k.height {
        push(
            field,
            format!(
                "{}x{} does not match the camera's {}x{}",
                image.width, image.height, k.width, k.height
            ),
        );
    }
    let expected = u64::from(image.width) * u64::from(image.height) * 3;
    if image.data.len() as u64 != expected {
        push(
            &format!("{field}.data"),
            format!(
                "{} bytes, expected width*height*3 = {expected}",
                image.data.len()
            ),
        );
    }
}
