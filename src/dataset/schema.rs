//! JSON schemas of the MCAP channels (schema encoding `jsonschema`, message encoding `json`).
//!
//! The `foxglove.*` schemas have the field structure of Foxglove's published schemas (time as
//! `{sec, nsec}`, `Vector3 {x, y, z}`, `Quaternion {x, y, z, w}`, image bytes base64 in a string), so
//! Foxglove's panels read the topics; python_bridge/tests/foxglove_schemas.py checks them and every message
//! against Foxglove's own. `knowdemo.Action` is this project's.

use serde_json::{json, Value};

/// Schema name of the joint-state channel.
pub const JOINT_STATES: &str = "foxglove.JointStates";
/// Schema name of the transform channel.
pub const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// Schema name of the end-effector pose channel.
pub const POSE_IN_FRAME: &str = "foxglove.PoseInFrame";
/// Schema name of the image channel.
pub const COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
/// Schema name of the camera calibration channel.
pub const CAMERA_CALIBRATION: &str = "foxglove.CameraCalibration";
/// Schema name of the action channel.
pub const ACTION: &str = "knowdemo.Action";

/// Topic of `foxglove.JointStates` messages (one per frame).
pub const TOPIC_JOINT_STATES: &str = "/joint_states";
/// Topic of `foxglove.JointStates` messages of the scene's articulated joints, named `<entity>/<joint>`
/// (one per frame, in scenes that have such joints).
pub const TOPIC_SCENE_JOINT_STATES: &str = "/scene/joint_states";
/// Topic of `foxglove.FrameTransform` messages (per frame: the TCP, the wrist camera when recorded and
/// every object; the fixed camera once).
pub const TOPIC_TF: &str = "/tf";
/// Topic of `foxglove.PoseInFrame` messages (the TCP pose, one per frame).
pub const TOPIC_TCP_POSE: &str = "/tcp_pose";
/// Topic of `foxglove.CompressedImage` messages (one per frame with an image).
pub const TOPIC_IMAGE: &str = "/camera/image";
/// Topic of `foxglove.CameraCalibration` messages (one per image).
pub const TOPIC_CALIBRATION: &str = "/camera/calibration";
/// Topic of the wrist camera's `foxglove.CompressedImage` messages (one per frame with a wrist image).
pub const TOPIC_WRIST_IMAGE: &str = "/wrist/image";
/// Topic of the wrist camera's `foxglove.CameraCalibration` messages (one per wrist image).
pub const TOPIC_WRIST_CALIBRATION: &str = "/wrist/calibration";
/// Topic of `knowdemo.Action` messages (one per frame).
pub const TOPIC_ACTIONS: &str = "/actions";

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        }
    })
}

fn vector3(description: &str) -> Value {
    json!({
        "title": "foxglove.Vector3",
        "description": description,
        "type": "object",
        "properties": {
            "x": {"type": "number", "description": "x component"},
            "y": {"type": "number", "description": "y component"},
            "z": {"type": "number", "description": "z component"}
        }
    })
}

fn quaternion(description: &str) -> Value {
    json!({
        "title": "foxglove.Quaternion",
        "description": description,
        "type": "object",
        "properties": {
            "x": {"type": "number", "description": "x component"},
            "y": {"type": "number", "description": "y component"},
            "z": {"type": "number", "description": "z component"},
            "w": {"type": "number", "description": "w component"}
        }
    })
}

fn frame_id(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn schema(name: &str, description: &str, properties: Value) -> Value {
    json!({
        "title": name,
        "description": description,
        "$comment": "knowdemo; field structure of Foxglove's JSON schemas",
        "type": "object",
        "properties": properties
    })
}

fn matrix(len: usize, description: &str) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": len, "maxItems": len, "description": description})
}

/// The schema text for `name` (one of the schema constants), or `None` for an unknown name.
pub fn schema_text(name: &str) -> Option<String> {
    let value = match name {
        JOINT_STATES => schema(
            JOINT_STATES,
            "The state of a set of joints: on /joint_states the 7 arm joints (radians), then the gripper width (metres); on /scene/joint_states the scene's articulated joints named <entity>/<joint> (radians or metres, positions only)",
            json!({
                "timestamp": time("Timestamp of the joint state"),
                "joints": {
                    "type": "array",
                    "description": "One entry per joint",
                    "items": {
                        "type": "object",
                        "properties": {
                            "name": {"type": "string", "description": "Joint name"},
                            "position": {"type": "number", "description": "Position (rad or m)"},
                            "velocity": {"type": "number", "description": "Velocity (rad/s or m/s)"},
                            "acceleration": {"type": "number", "description": "Acceleration (rad/s^2 or m/s^2); not recorded"},
                            "effort": {"type": "number", "description": "Effort (N m or N); not recorded"}
                        }
                    }
                }
            }),
        ),
        FRAME_TRANSFORM => schema(
            FRAME_TRANSFORM,
            "A transform between two reference frames in 3D space",
            json!({
                "timestamp": time("Timestamp of the transform"),
                "parent_frame_id": frame_id("Name of the parent frame"),
                "child_frame_id": frame_id("Name of the child frame"),
                "translation": vector3("Translation component of the transform (metres)"),
                "rotation": quaternion("Rotation component of the transform")
            }),
        ),
        POSE_IN_FRAME => schema(
            POSE_IN_FRAME,
            "A timestamped pose in a reference frame",
            json!({
                "timestamp": time("Timestamp of the pose"),
                "frame_id": frame_id("Frame of reference of the pose"),
                "pose": {
                    "title": "foxglove.Pose",
                    "description": "Pose in 3D space",
                    "type": "object",
                    "properties": {
                        "position": vector3("Position (metres)"),
                        "orientation": quaternion("Orientation")
                    }
                }
            }),
        ),
        COMPRESSED_IMAGE => schema(
            COMPRESSED_IMAGE,
            "A compressed image",
            json!({
                "timestamp": time("Timestamp of the image"),
                "frame_id": frame_id("Optical frame of the camera (+x right, +y down, +z into the image)"),
                "data": {"type": "string", "contentEncoding": "base64", "description": "Compressed image data"},
                "format": {"type": "string", "description": "Image format: `jpeg` or `png`"}
            }),
        ),
        CAMERA_CALIBRATION => schema(
            CAMERA_CALIBRATION,
            "Camera calibration parameters",
            json!({
                "timestamp": time("Timestamp of the calibration"),
                "frame_id": frame_id("Optical frame of the camera (+x right, +y down, +z into the image)"),
                "width": {"type": "integer", "minimum": 0, "description": "Image width"},
                "height": {"type": "integer", "minimum": 0, "description": "Image height"},
                "distortion_model": {"type": "string", "description": "Name of the distortion model (`plumb_bob`)"},
                "D": {"type": "array", "items": {"type": "number"}, "description": "Distortion parameters"},
                "K": matrix(9, "Intrinsic camera matrix (3x3 row-major): [fx 0 cx; 0 fy cy; 0 0 1]"),
                "R": matrix(9, "Rectification matrix (3x3 row-major; identity for a monocular camera)"),
                "P": matrix(12, "Projection matrix (3x4 row-major): [fx 0 cx 0; 0 fy cy 0; 0 0 1 0]")
            }),
        ),
        ACTION => schema(
            ACTION,
            "The action at a frame: TCP pose increment to the next frame (base frame) and the binary gripper command",
            json!({
                "timestamp": time("Timestamp of the frame the action is taken at"),
                "frame_id": frame_id("Frame the increments are expressed in (`world` = robot base)"),
                "translation": vector3("Position increment p[k+1] - p[k] (metres)"),
                "rotation_vector": vector3("Orientation increment log(R[k+1] R[k]^T) as axis times angle (radians)"),
                "gripper": {"type": "integer", "enum": [0, 1], "description": "1 = close (grasp), 0 = open"}
            }),
        ),
        _ => return None,
    };
    Some(value.to_string())
}

/// All schema names, in the order the writer registers them.
pub const ALL: [&str; 6] = [
    JOINT_STATES,
    FRAME_TRANSFORM,
    POSE_IN_FRAME,
    COMPRESSED_IMAGE,
    CAMERA_CALIBRATION,
    ACTION,
];
