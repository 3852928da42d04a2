//! The JSON messages of an episode's channels (Foxglove's schemas and `knowdemo.Action`): for each
//! message kind its encoder beside its decoder. Decoding errors name the file, topic and sequence number
//! ([`MessageContext`]).

use std::path::Path;

use base64::Engine as _;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};

use super::image_codec::{self, ImageFormat};
use crate::dataset::episode::{
    Action, CameraCalibration, Frame, RgbImage, ARM_JOINT_NAMES, GRIPPER_JOINT_NAME, WORLD_FRAME_ID,
};
use crate::dataset::DatasetError;

/// Image bytes in a `foxglove.CompressedImage` (and the older `foxglove.RawImage`): standard base64 with
/// padding.
const IMAGE_DATA: base64::engine::GeneralPurpose = base64::engine::general_purpose::STANDARD;

/// A frame time as a message log time (nanoseconds).
pub(super) fn time_ns(time_s: f64) -> u64 {
    // Validated finite and non-negative; the cast saturates beyond ~584 years.
    (time_s * 1e9).round() as u64
}

fn stamp(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

fn vec3(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn quat(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

/// Which message is being decoded, for the errors.
pub(super) struct MessageContext<'a> {
    pub path: &'a Path,
    pub topic: &'a str,
    pub sequence: u32,
}

impl MessageContext<'_> {
    /// A [`DatasetError::BadMessage`] about this message.
    pub fn err(&self, reason: impl Into<String>) -> DatasetError {
        DatasetError::BadMessage {
            path: self.path.to_path_buf(),
            topic: self.topic.to_owned(),
            sequence: self.sequence,
            reason: reason.into(),
        }
    }

    fn num(&self, value: &Value, field: &str) -> Result<f64, DatasetError> {
        let mut v = value;
        for key in field.split('.') {
            v = v
                .get(key)
                .ok_or_else(|| self.err(format!("missing field `{field}`")))?;
        }
        v.as_f64()
            .ok_or_else(|| self.err(format!("field `{field}` is not a number")))
    }

    fn vec3(&self, value: &Value, field: &str) -> Result<Vector3<f64>, DatasetError> {
        Ok(Vector3::new(
            self.num(value, &format!("{field}.x"))?,
            self.num(value, &format!("{field}.y"))?,
            self.num(value, &format!("{field}.z"))?,
        ))
    }

    fn pose(
        &self,
        value: &Value,
        position: &str,
        orientation: &str,
    ) -> Result<Isometry3<f64>, DatasetError> {
        let p = self.vec3(value, position)?;
        let q = Quaternion::new(
            self.num(value, &format!("{orientation}.w"))?,
            self.num(value, &format!("{orientation}.x"))?,
            self.num(value, &format!("{orientation}.y"))?,
            self.num(value, &format!("{orientation}.z"))?,
        );
        Ok(Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

/// `foxglove.JointStates`: the 7 arm joints, then the gripper width as joint `panda_gripper_width`. No
/// `effort`: it is not recorded, and Foxglove's schema has it optional (a number when present).
pub(super) fn encode_joint_states(t_ns: u64, frame: &Frame) -> Value {
    let mut joints: Vec<Value> = ARM_JOINT_NAMES
        .iter()
        .zip(
            frame
                .joint_positions_rad
                .iter()
                .zip(frame.joint_velocities_rad_s.iter()),
        )
        .map(|(name, (q, v))| json!({"name": name, "position": q, "velocity": v}))
        .collect();
    joints.push(json!({
        "name": GRIPPER_JOINT_NAME,
        "position": frame.gripper_width_m,
        "velocity": frame.gripper_velocity_m_s,
    }));
    json!({"timestamp": stamp(t_ns), "joints": joints})
}

/// The `joints` array of a `foxglove.JointStates` message.
fn joints_of<'v>(cx: &MessageContext<'_>, value: &'v Value) -> Result<&'v [Value], DatasetError> {
    value
        .get("joints")
        .and_then(Value::as_array)
        .map(Vec::as_slice)
        .ok_or_else(|| cx.err("missing array `joints`"))
}

/// Reads a [`encode_joint_states`] message into `frame`'s joint and gripper fields.
pub(super) fn decode_joint_states(
    cx: &MessageContext<'_>,
    value: &Value,
    frame: &mut Frame,
) -> Result<(), DatasetError> {
    let joints = joints_of(cx, value)?;
    for (i, joint) in joints.iter().enumerate() {
        let position = cx.num(joint, "position")?;
        let velocity = cx.num(joint, "velocity")?;
        if let (Some(q), Some(v)) = (
            frame.joint_positions_rad.get_mut(i),
            frame.joint_velocities_rad_s.get_mut(i),
        ) {
            *q = position;
            *v = velocity;
        } else if i == ARM_JOINT_NAMES.len() {
            frame.gripper_width_m = position;
            frame.gripper_velocity_m_s = velocity;
        } else {
            return Err(cx.err(format!("{} joints, expected 8", joints.len())));
        }
    }
    Ok(())
}

/// `foxglove.JointStates` of the scene's articulated joints, named `<entity>/<joint>`: positions only.
pub(super) fn encode_scene_joint_states(t_ns: u64, frame: &Frame) -> Value {
    let joints: Vec<Value> = frame
        .scene_joint_positions
        .iter()
        .map(|(name, q)| json!({"name": name, "position": q}))
        .collect();
    json!({"timestamp": stamp(t_ns), "joints": joints})
}

/// Reads an [`encode_scene_joint_states`] message into `frame`'s scene joint positions.
pub(super) fn decode_scene_joint_states(
    cx: &MessageContext<'_>,
    value: &Value,
    frame: &mut Frame,
) -> Result<(), DatasetError> {
    for joint in joints_of(cx, value)? {
        let name = joint
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| cx.err("a joint without a `name` string"))?;
        let position = cx.num(joint, "position")?;
        frame
            .scene_joint_positions
            .insert(name.to_owned(), position);
    }
    Ok(())
}

/// `foxglove.FrameTransform`: `world -> child`.
pub(super) fn encode_transform(t_ns: u64, child: &str, pose: &Isometry3<f64>) -> Value {
    json!({
        "timestamp": stamp(t_ns),
        "parent_frame_id": WORLD_FRAME_ID,
        "child_frame_id": child,
        "translation": vec3(&pose.translation.vector),
        "rotation": quat(&pose.rotation),
    })
}

/// The child frame id and `world_from_child` of a transform message.
pub(super) fn decode_transform<'v>(
    cx: &MessageContext<'_>,
    value: &'v Value,
) -> Result<(&'v str, Isometry3<f64>), DatasetError> {
    let child = value
        .get("child_frame_id")
        .and_then(Value::as_str)
        .ok_or_else(|| cx.err("missing `child_frame_id`"))?;
    Ok((child, cx.pose(value, "translation", "rotation")?))
}

/// `foxglove.PoseInFrame`: the TCP in the world frame.
pub(super) fn encode_tcp_pose(t_ns: u64, world_from_tcp: &Isometry3<f64>) -> Value {
    json!({
        "timestamp": stamp(t_ns),
        "frame_id": WORLD_FRAME_ID,
        "pose": {"position": vec3(&world_from_tcp.translation.vector), "orientation": quat(&world_from_tcp.rotation)},
    })
}

/// The pose of a [`encode_tcp_pose`] message.
pub(super) fn decode_tcp_pose(
    cx: &MessageContext<'_>,
    value: &Value,
) -> Result<Isometry3<f64>, DatasetError> {
    cx.pose(value, "pose.position", "pose.orientation")
}

/// `knowdemo.Action`: the TCP motion to the next frame and the gripper command (1: close).
pub(super) fn encode_action(t_ns: u64, a: &Action) -> Value {
    json!({
        "timestamp": stamp(t_ns),
        "frame_id": WORLD_FRAME_ID,
        "translation": vec3(&a.translation_m),
        "rotation_vector": vec3(&a.rotation_vector_rad),
        "gripper": u8::from(a.gripper_close),
    })
}

/// The action of a [`encode_action`] message.
pub(super) fn decode_action(
    cx: &MessageContext<'_>,
    value: &Value,
) -> Result<Action, DatasetError> {
    Ok(Action {
        translation_m: cx.vec3(value, "translation")?,
        rotation_vector_rad: cx.vec3(value, "rotation_vector")?,
        gripper_close: cx.num(value, "gripper")? >= 0.5,
    })
}

/// `foxglove.CompressedImage`: the image as JPEG or PNG bytes (`format`), base64 in the `data` string.
/// Fails only on an image whose size does not match its bytes.
pub(super) fn encode_image(
    t_ns: u64,
    frame_id: &str,
    image: &RgbImage,
    format: ImageFormat,
) -> Result<Value, String> {
    let bytes = image_codec::encode(image, format)?;
    Ok(json!({
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "format": format.as_str(),
        "data": IMAGE_DATA.encode(bytes),
    }))
}

/// The image of a [`encode_image`] message, or of a `foxglove.RawImage` (`rgb8`) as earlier episodes
/// recorded them.
pub(super) fn decode_image(
    cx: &MessageContext<'_>,
    value: &Value,
) -> Result<RgbImage, DatasetError> {
    let data = value
        .get("data")
        .and_then(Value::as_str)
        .and_then(|text| IMAGE_DATA.decode(text).ok())
        .ok_or_else(|| cx.err("`data` is not base64"))?;
    if let Some(format) = value.get("format") {
        let format = format
            .as_str()
            .ok_or_else(|| cx.err("`format` is not a string"))?;
        return image_codec::decode(&data, format).map_err(|e| cx.err(e));
    }
    let width = cx.num(value, "width")? as u32;
    let height = cx.num(value, "height")? as u32;
    Ok(RgbImage {
        width,
        height,
        data,
    })
}

/// The encoded bytes of a `foxglove.CompressedImage` and its format; a `foxglove.RawImage` (`rgb8`) is
/// encoded as PNG.
pub(super) fn stored_image(
    cx: &MessageContext<'_>,
    value: &Value,
) -> Result<(String, Vec<u8>), DatasetError> {
    if let Some(format) = value.get("format") {
        let format = format
            .as_str()
            .ok_or_else(|| cx.err("`format` is not a string"))?;
        let data = value
            .get("data")
            .and_then(Value::as_str)
            .and_then(|text| IMAGE_DATA.decode(text).ok())
            .ok_or_else(|| cx.err("`data` is not base64"))?;
        return Ok((format.to_owned(), data));
    }
    let image = decode_image(cx, value)?;
    let png = image_codec::encode(&image, image_codec::ImageFormat::Png).map_err(|e| cx.err(e))?;
    Ok(("png".to_owned(), png))
}

/// `foxglove.CameraCalibration` of the pinhole camera (no distortion). Not decoded: readers take the
/// camera from the `episode.camera` metadata.
pub(super) fn encode_calibration(t_ns: u64, camera: &CameraCalibration) -> Value {
    let k = &camera.intrinsics;
    json!({
        "timestamp": stamp(t_ns),
        "frame_id": camera.frame_id,
        "width": k.width,
        "height": k.height,
        "distortion_model": "plumb_bob",
        "D": [0.0, 0.0, 0.0, 0.0, 0.0],
        "K": [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "P": [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cx() -> MessageContext<'static> {
        MessageContext {
            path: Path::new("e.mcap"),
            topic: "/camera/image",
            sequence: 3,
        }
    }

    #[test]
    fn raw_image_data_is_padded_standard_base64() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("foobar", "Zm9vYmFy"),
        ] {
            let raw = json!({"width": 1, "height": 1, "encoding": "rgb8", "data": coded});
            assert_eq!(decode_image(&cx(), &raw).unwrap().data, plain.as_bytes());
        }
        let bad = json!({"width": 1, "height": 1, "data": "Zm9*"});
        let err = decode_image(&cx(), &bad).unwrap_err().to_string();
        assert!(err.contains("message 3 on `/camera/image`"), "{err}");
        assert!(err.contains("`data` is not base64"), "{err}");
    }

    #[test]
    fn compressed_images_round_trip_and_name_their_format() {
        let image = RgbImage {
            width: 4,
            height: 2,
            data: (0..24).map(|v| (v * 10) as u8).collect(),
        };
        let png = encode_image(7, "camera", &image, ImageFormat::Png).unwrap();
        assert_eq!(png["format"], "png");
        assert!(png.get("width").is_none() && png.get("encoding").is_none());
        assert_eq!(decode_image(&cx(), &png).unwrap(), image);
        let jpeg = encode_image(7, "camera", &image, ImageFormat::Jpeg).unwrap();
        assert_eq!(jpeg["format"], "jpeg");
        assert_eq!(decode_image(&cx(), &jpeg).unwrap().width, 4);
        let odd = json!({"format": "webp", "data": ""});
        let err = decode_image(&cx(), &odd).unwrap_err().to_string();
        assert!(err.contains("unknown image format `webp`"), "{err}");
    }

    #[test]
    fn joint_states_carry_no_effort() {
        let frame = crate::dataset::sample::drawer_storage_episode(
            2,
            crate::dataset::sample::Closure::PanelPush,
            0,
            0,
        )
        .frames
        .remove(0);
        let message = encode_joint_states(5, &frame);
        let joints = message["joints"].as_array().unwrap();
        assert_eq!(joints.len(), 8);
        assert!(joints.iter().all(|j| j.get("effort").is_none()));
    }

    #[test]
    fn poses_and_actions_decode_what_was_encoded() {
        let pose = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let message = encode_transform(5, "cup", &pose);
        let (child, back) = decode_transform(&cx(), &message).unwrap();
        assert_eq!(child, "cup");
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-12);
        let tcp = decode_tcp_pose(&cx(), &encode_tcp_pose(5, &pose)).unwrap();
        assert!(tcp.rotation.angle_to(&pose.rotation) < 1e-12);
        let action = Action {
            translation_m: Vector3::new(0.01, 0.0, -0.02),
            rotation_vector_rad: Vector3::new(0.0, 0.1, 0.0),
            gripper_close: true,
        };
        assert_eq!(
            decode_action(&cx(), &encode_action(5, &action)).unwrap(),
            action
        );
        let missing = decode_action(&cx(), &json!({"translation": {"x": 0.0}})).unwrap_err();
        assert!(missing
            .to_string()
            .contains("missing field `translation.y`"));
    }
}
