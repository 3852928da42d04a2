//! The contact simulation through the bridge (`knowdemo_bridge.simulate.simulate`, a JSON call): a
//! [`SimulationRequest`] out, a [`Rollout`] back. Poses cross as row-major 4x4 lists in the world frame,
//! images as base64 rgb8. A diverging simulation is a [`SimStatus::Diverged`] rollout, not an error.

use std::collections::BTreeMap;

use knowdemo_ffi::{Bridge, BridgeError};
use serde::Deserialize;
use serde_json::json;

use crate::dataset::RgbImage;
use crate::plan::trajectory::{GripperCommand, JointTrajectory, SegmentKind};
use crate::scene::{pose_from_row_major, SceneError};
use crate::validate::rollout::{
    Contact, GeometryRef, Rollout, RolloutFrame, SimStatus, SimulationOptions, SimulationRequest,
};

/// Errors of the simulation call: the bridge failed (bad request, Python fault) or the reply is malformed.
#[derive(Debug, thiserror::Error)]
pub enum SimulationBackendError {
    #[error(transparent)]
    Bridge(#[from] BridgeError),
    #[error("simulate: unexpected reply: {0}")]
    Reply(String),
    #[error("simulate: the trajectory is empty")]
    EmptyTrajectory,
    #[error("simulate: {field} must be a positive finite number, got {value}")]
    BadOption { field: &'static str, value: f64 },
    /// The request's scene file does not load.
    #[error("simulate: {0}")]
    Scene(#[from] SceneError),
    /// The simulation failed inside a worker process (`reason` as [`BridgeError::reason`]).
    #[error("simulate (worker): {message}")]
    Worker { reason: String, message: String },
}

#[derive(Deserialize)]
struct RawContact {
    a: String,
    b: String,
    max_normal_force_n: f64,
}

#[derive(Deserialize)]
struct Reply {
    status: String,
    reason: Option<String>,
    sim_time_s: f64,
    wall_time_s: f64,
    rate_hz: f64,
    time_step: f64,
    image_width: u32,
    image_height: u32,
    #[serde(flatten)]
    streams: Streams,
}

/// The recorded streams of a rollout reply (`knowdemo_bridge.simulate.new_streams`), one entry per frame.
#[derive(Deserialize)]
pub(super) struct Streams {
    time_s: Vec<f64>,
    q: Vec<[f64; 7]>,
    qd: Vec<[f64; 7]>,
    fingers_m: Vec<[f64; 2]>,
    world_from_tcp: Vec<Vec<f64>>,
    entities: BTreeMap<String, Vec<Vec<f64>>>,
    joints: BTreeMap<String, Vec<f64>>,
    contacts: Vec<Vec<RawContact>>,
    images: Vec<String>,
    /// The wrist camera's images (requests with a wrist camera only).
    #[serde(default)]
    wrist_images: Vec<String>,
    grasping: Vec<bool>,
    /// The gripper command in force per frame (closed-loop replies only).
    #[serde(default)]
    pub(super) gripper_close: Vec<bool>,
}

fn trajectory_json(t: &JointTrajectory) -> serde_json::Value {
    json!({
        "time_s": t.samples.iter().map(|s| s.time_s).collect::<Vec<_>>(),
        "q": t.samples.iter().map(|s| s.q.to_vec()).collect::<Vec<_>>(),
        "qd": t.samples.iter().map(|s| s.qd.to_vec()).collect::<Vec<_>>(),
        "gripper_width_m": t.samples.iter().map(|s| s.gripper.width_m()).collect::<Vec<_>>(),
        "gripper_close": t
            .samples
            .iter()
            .map(|s| matches!(s.gripper, GripperCommand::Close))
            .collect::<Vec<_>>(),
    })
}

/// The settings of `options` as the bridge reads them (request keys; the bridge has no values of its own).
pub fn options_json(options: &SimulationOptions) -> serde_json::Value {
    let o = options;
    json!({
        "time_step": o.time_step_s,
        "control_dt": o.control_dt_s,
        "settle_s": o.settle_s,
        "grasp_force_n": o.grasp_force_n,
        "contact_model": o.contact_model.as_str(),
        "sap_near_rigid_threshold": o.sap_near_rigid_threshold,
        "max_speed": o.max_speed,
        "max_penetration_m": o.max_penetration_m,
        "grasp_release_margin_m": o.grasp_release_margin_m,
        "finger_speed_m_s": o.finger_speed_m_s,
        "joint_damping": o.joint_damping,
        "arm_kp": o.arm_kp,
        "arm_kd": o.arm_kd,
        "finger_kp": o.finger_kp,
        "finger_kd": o.finger_kd,
        "finger_pads": o.finger_pads,
        "plant": o.plant,
    })
}

/// The Panda's constants the simulation reads from its request ([`crate::robot`]): the gripper's largest
/// opening and the effort limits of actuators the bridge adds.
pub fn robot_json() -> [(&'static str, serde_json::Value); 2] {
    use crate::robot::{EFFORT_N_M, FINGER_EFFORT_N, GRIPPER_MAX_WIDTH_M};
    [
        ("gripper_max_width_m", json!(GRIPPER_MAX_WIDTH_M)),
        (
            "effort_limits",
            json!({"arm": EFFORT_N_M, "finger": FINGER_EFFORT_N}),
        ),
    ]
}

/// The request as the bridge reads it: the scene as Rust resolved it ([`super::scene::bridge_scene_of`]),
/// the layout, the trajectory, the recording, [`options_json`] and [`robot_json`].
///
/// Errors: [`SimulationBackendError::Scene`] when the request's scene file does not load.
pub fn request_json(
    request: &SimulationRequest,
) -> Result<serde_json::Value, SimulationBackendError> {
    let mut v = base_json(
        &request.options,
        &request.scene,
        &request.layout,
        request.camera.as_ref(),
        request.wrist_camera.as_ref(),
    )?;
    v["trajectory"] = trajectory_json(&request.trajectory);
    v["rate_hz"] = json!(request.rate_hz);
    v["render"] = json!(request.render);
    Ok(v)
}

/// What every simulation request holds: [`options_json`], the scene as Rust resolved it
/// ([`super::scene::bridge_scene_of`]), the layout, [`robot_json`], the camera when given and the wrist
/// camera when given ([`wrist_camera_json`]).
///
/// Errors: [`SimulationBackendError::Scene`] when the scene file does not load.
pub(super) fn base_json(
    options: &SimulationOptions,
    scene: &std::path::Path,
    layout: &serde_json::Value,
    camera: Option<&crate::scene::Camera>,
    wrist_camera: Option<&crate::dataset::WristCamera>,
) -> Result<serde_json::Value, SimulationBackendError> {
    let mut v = options_json(options);
    v["scene"] = json!(super::scene::bridge_scene_of(scene)?);
    v["layout"] = layout.clone();
    for (key, value) in robot_json() {
        v[key] = value;
    }
    if let Some(camera) = camera {
        v["camera"] = camera.to_json();
    }
    if let Some(wrist) = wrist_camera {
        v["wrist_camera"] = wrist_camera_json(wrist);
    }
    Ok(v)
}

/// The wrist camera as the bridge reads it: the intrinsics of a request camera and `tcp_from_camera`
/// (row-major 4x4) instead of a world pose; no `background` (the view moves with the hand).
pub fn wrist_camera_json(wrist: &crate::dataset::WristCamera) -> serde_json::Value {
    let k = &wrist.intrinsics;
    json!({
        "name": wrist.frame_id,
        "width": k.width, "height": k.height,
        "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
        "tcp_from_camera": crate::scene::layout::matrix_row_major(&wrist.tcp_from_camera),
    })
}

fn pose(v: &[f64], what: &str) -> Result<nalgebra::Isometry3<f64>, SimulationBackendError> {
    pose_from_row_major(v)
        .ok_or_else(|| SimulationBackendError::Reply(format!("{what} is not a 4x4 pose")))
}

/// The trajectory sample at or last before `t` (relative to the first sample).
fn command_at(t: &JointTrajectory, time_s: f64) -> (GripperCommand, Option<SegmentKind>) {
    let t0 = t.samples.first().map(|s| s.time_s).unwrap_or(0.0);
    let end = t.samples.last().map(|s| s.time_s - t0).unwrap_or(0.0);
    let k = t
        .samples
        .partition_point(|s| s.time_s - t0 <= time_s + 1e-9)
        .saturating_sub(1);
    match t.samples.get(k) {
        Some(s) => (
            s.gripper,
            if time_s > end + 1e-9 { None } else { s.segment },
        ),
        None => (GripperCommand::Open, None),
    }
}

/// Simulates the request's trajectory in Drake (SAP) and records it.
///
/// Errors: [`SimulationBackendError::EmptyTrajectory`], [`SimulationBackendError::BadOption`] (a rate or
/// step that is not positive, a negative settling time or force); the bridge's errors (a missing scene file, a Python
/// fault); a malformed reply. A diverged simulation is `Ok` with [`SimStatus::Diverged`].
pub fn simulate(request: &SimulationRequest) -> Result<Rollout, SimulationBackendError> {
    check_request(request)?;
    let bridge = Bridge::get()?;
    let reply = {
        let _one_at_a_time = super::scene::drake_lock();
        knowdemo_ffi::json::call(
            bridge,
            "simulate.simulate",
            "simulate",
            "simulate",
            &request_json(request)?,
        )?
    };
    rollout_from_reply(request, reply)
}

/// The request's own checks, before any simulation: a non-empty trajectory, positive rates, steps,
/// divergence limits, finger speed and gain, non-negative settling time, force, release margin, damping
/// and near-rigid threshold.
///
/// Errors: [`SimulationBackendError::EmptyTrajectory`], [`SimulationBackendError::BadOption`].
pub fn check_request(request: &SimulationRequest) -> Result<(), SimulationBackendError> {
    if request.trajectory.is_empty() {
        return Err(SimulationBackendError::EmptyTrajectory);
    }
    let o = &request.options;
    for (field, value) in [
        ("rate_hz", request.rate_hz),
        ("options.time_step_s", o.time_step_s),
        ("options.control_dt_s", o.control_dt_s),
        ("options.max_speed", o.max_speed),
        ("options.max_penetration_m", o.max_penetration_m),
        ("options.finger_speed_m_s", o.finger_speed_m_s),
        ("options.finger_kp", o.finger_kp),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(SimulationBackendError::BadOption { field, value });
        }
    }
    for (field, value) in [
        ("options.settle_s", o.settle_s),
        ("options.grasp_force_n", o.grasp_force_n),
        ("options.grasp_release_margin_m", o.grasp_release_margin_m),
        ("options.joint_damping", o.joint_damping),
        (
            "options.sap_near_rigid_threshold",
            o.sap_near_rigid_threshold,
        ),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(SimulationBackendError::BadOption { field, value });
        }
    }
    Ok(())
}

/// The rollout of the bridge's reply (`knowdemo_bridge.simulate.simulate`'s dict as JSON) to `request`.
///
/// Errors: [`SimulationBackendError::Reply`] for a malformed reply.
pub fn rollout_from_reply(
    request: &SimulationRequest,
    reply: serde_json::Value,
) -> Result<Rollout, SimulationBackendError> {
    let r: Reply =
        serde_json::from_value(reply).map_err(|e| SimulationBackendError::Reply(e.to_string()))?;
    let wrist_size = request
        .wrist_camera
        .as_ref()
        .map(|w| (w.intrinsics.width, w.intrinsics.height));
    let frames = frames_from_streams(
        r.streams,
        (r.image_width, r.image_height),
        wrist_size,
        |_, time_s| command_at(&request.trajectory, time_s),
    )?;
    let status = match r.status.as_str() {
        "ok" => SimStatus::Completed,
        _ => SimStatus::Diverged {
            reason: r.reason.unwrap_or_else(|| r.status.clone()),
        },
    };
    Ok(Rollout {
        status,
        rate_hz: r.rate_hz,
        time_step_s: r.time_step,
        sim_time_s: r.sim_time_s,
        wall_time_s: r.wall_time_s,
        trajectory_end_s: request.trajectory.duration_s(),
        frames,
    })
}

/// The frames of a reply's streams; `(width, height)` of its images and of its wrist images (`None`: the
/// request had no wrist camera, the reply has no wrist images), `command(k, time_s)` the gripper command
/// and segment of frame `k`.
///
/// Errors: [`SimulationBackendError::Reply`] for streams of unequal length or malformed entries.
pub(super) fn frames_from_streams(
    r: Streams,
    (image_width, image_height): (u32, u32),
    wrist_size: Option<(u32, u32)>,
    command: impl Fn(usize, f64) -> (GripperCommand, Option<SegmentKind>),
) -> Result<Vec<RolloutFrame>, SimulationBackendError> {
    let n = r.time_s.len();
    if r.q.len() != n || r.qd.len() != n || r.fingers_m.len() != n || r.contacts.len() != n {
        return Err(SimulationBackendError::Reply(format!(
            "streams of unequal length (time_s has {n})"
        )));
    }
    let mut frames = Vec::with_capacity(n);
    for (k, contacts) in r.contacts.into_iter().enumerate() {
        let (Some(&time_s), Some(&q), Some(&qd), Some(&fingers), Some(tcp)) = (
            r.time_s.get(k),
            r.q.get(k),
            r.qd.get(k),
            r.fingers_m.get(k),
            r.world_from_tcp.get(k),
        ) else {
            return Err(SimulationBackendError::Reply(format!("frame {k} missing")));
        };
        let mut world_from_entity = BTreeMap::new();
        for (id, poses) in &r.entities {
            let Some(m) = poses.get(k) else {
                return Err(SimulationBackendError::Reply(format!(
                    "entities.{id}[{k}] missing"
                )));
            };
            world_from_entity.insert(id.clone(), pose(m, &format!("entities.{id}[{k}]"))?);
        }
        let mut joint_positions: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
        for (name, values) in &r.joints {
            let (Some((entity, joint)), Some(&q)) = (name.split_once('/'), values.get(k)) else {
                return Err(SimulationBackendError::Reply(format!("joints.{name}[{k}]")));
            };
            joint_positions
                .entry(entity.to_string())
                .or_default()
                .insert(joint.to_string(), q);
        }
        let contacts = contacts
            .into_iter()
            .map(
                |c| match (GeometryRef::parse(&c.a), GeometryRef::parse(&c.b)) {
                    (Some(a), Some(b)) => Ok(Contact {
                        a,
                        b,
                        max_normal_force_n: c.max_normal_force_n,
                    }),
                    _ => Err(SimulationBackendError::Reply(format!(
                        "contacts[{k}]: {} / {} are not model/link/geometry",
                        c.a, c.b
                    ))),
                },
            )
            .collect::<Result<Vec<_>, _>>()?;
        let image = decoded_image(r.images.get(k), (image_width, image_height), "images", k)?;
        let wrist_image = match wrist_size {
            Some(size) => decoded_image(r.wrist_images.get(k), size, "wrist_images", k)?,
            None => None,
        };
        let (gripper, segment) = command(k, time_s);
        frames.push(RolloutFrame {
            time_s,
            q,
            qd,
            finger_positions_m: fingers,
            gripper,
            grasping: r.grasping.get(k).copied().unwrap_or(false),
            segment,
            world_from_tcp: pose(tcp, &format!("world_from_tcp[{k}]"))?,
            world_from_entity,
            joint_positions,
            contacts,
            image,
            wrist_image,
        });
    }
    Ok(frames)
}

/// The image of a reply's base64 rgb8 `text` (`None`: no image), `(width, height)` pixels; `what[k]`
/// names it in the error.
fn decoded_image(
    text: Option<&String>,
    (width, height): (u32, u32),
    what: &str,
    k: usize,
) -> Result<Option<RgbImage>, SimulationBackendError> {
    let Some(text) = text else {
        return Ok(None);
    };
    let data = base64::Engine::decode(&base64::engine::general_purpose::STANDARD, text)
        .ok()
        .ok_or_else(|| SimulationBackendError::Reply(format!("{what}[{k}]")))?;
    Ok(Some(RgbImage {
        width,
        height,
        data,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::trajectory::TrajectorySample;

    fn request(rate_hz: f64) -> SimulationRequest {
        let sample = TrajectorySample {
            time_s: 0.0,
            q: [0.0; 7],
            qd: [0.0; 7],
            qdd: [0.0; 7],
            gripper: GripperCommand::Open,
            segment: None,
        };
        let mut r = SimulationRequest::new(
            "scene.json".into(),
            serde_json::Value::Null,
            JointTrajectory::new(vec![sample]),
        );
        r.rate_hz = rate_hz;
        r
    }

    #[test]
    fn bad_requests_fail_before_the_bridge() {
        let mut empty = request(10.0);
        empty.trajectory.samples.clear();
        assert!(matches!(
            simulate(&empty),
            Err(SimulationBackendError::EmptyTrajectory)
        ));
        assert!(matches!(
            simulate(&request(0.0)),
            Err(SimulationBackendError::BadOption {
                field: "rate_hz",
                ..
            })
        ));
        let mut r = request(10.0);
        r.options.settle_s = -1.0;
        assert!(matches!(
            simulate(&r),
            Err(SimulationBackendError::BadOption {
                field: "options.settle_s",
                ..
            })
        ));
    }

    #[test]
    fn commands_are_looked_up_at_or_before_the_frame_time() {
        let mut a = request(10.0).trajectory;
        let mut b = a.samples[0].clone();
        b.time_s = 0.5;
        b.gripper = GripperCommand::Close;
        b.segment = Some(SegmentKind::Hold);
        a.samples.push(b);
        assert_eq!(command_at(&a, 0.2).0, GripperCommand::Open);
        assert_eq!(
            command_at(&a, 0.5),
            (GripperCommand::Close, Some(SegmentKind::Hold))
        );
        assert_eq!(command_at(&a, 1.5), (GripperCommand::Close, None));
    }
}
