//! The video calls of `knowdemo track` and `knowdemo extract`: marker tracking
//! (`knowdemo_bridge.track.track`), checkerboard calibration (`knowdemo_bridge.calibrate.calibrate_request`)
//! and frame sampling (`knowdemo_bridge.frames.sample`), as JSON calls through the bridge.
//!
//! A Python `ValueError` raised for bad input (the tracker's `TrackInputError` and `TrackingError`, which
//! name the file and the field) becomes [`VideoCallError::Input`]; anything else is a fault.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{Backend, BackendError};

/// Python exception types that mean bad input (the message names the file and field).
const INPUT_ERRORS: [&str; 2] = ["TrackInputError", "TrackingError"];

/// Errors of a video call.
#[derive(Debug, thiserror::Error)]
pub enum VideoCallError {
    /// A video, camera, marker file or option that does not validate (the bridge's message).
    #[error("{message}")]
    Input { call: String, message: String },
    /// A fault: the bridge, the environment, an unexpected exception.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// The bridge answered with something other than the documented response.
    #[error("{call} returned an unexpected response: {message}")]
    Response { call: String, message: String },
}

/// What `knowdemo_bridge.track.track` returns: the files written and a summary per track.
#[derive(Debug, Clone, Deserialize)]
pub struct TrackResponse {
    pub files: Vec<PathBuf>,
    pub tracks: std::collections::BTreeMap<String, TrackSummary>,
}

/// The bridge's summary of one track.
#[derive(Debug, Clone, Deserialize)]
pub struct TrackSummary {
    pub samples: usize,
    pub gaps: usize,
    pub frames_without_pose: usize,
    pub median_reprojection_px: f64,
    pub max_reprojection_px: f64,
}

/// A frame sampling request: every frame nearest to `start_s + k / fps_hz` within `[start_s, end_s]`.
#[derive(Debug, Clone, Serialize)]
pub struct FrameRequest {
    pub video: PathBuf,
    pub fps_hz: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// Frames wider than this are scaled down, pixels.
    pub max_width_px: u32,
    /// JPEG quality, 1..100.
    pub jpeg_quality: u8,
}

/// One sampled video frame: its index in the video, its time and the JPEG image as a data URL.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoFrame {
    pub index: u64,
    pub t_s: f64,
    pub data_url: String,
}

/// What `knowdemo_bridge.frames.sample` returns.
#[derive(Debug, Clone, Deserialize)]
pub struct FrameResponse {
    pub frames: Vec<VideoFrame>,
    /// Time of the video's last frame, seconds.
    pub duration_s: f64,
    pub width: u32,
    pub height: u32,
}

fn call(
    backend: &Backend,
    name: &'static str,
    module: &str,
    function: &str,
    request: &serde_json::Value,
) -> Result<serde_json::Value, VideoCallError> {
    backend
        .call_json(name, module, function, request)
        .map_err(|e| match &e.source {
            knowdemo_ffi::BridgeError::Python {
                py_type, message, ..
            } if INPUT_ERRORS.contains(&py_type.as_str()) => VideoCallError::Input {
                call: name.to_string(),
                message: message.clone(),
            },
            _ => VideoCallError::Backend(e),
        })
}

fn parse<T: serde::de::DeserializeOwned>(
    name: &str,
    value: serde_json::Value,
) -> Result<T, VideoCallError> {
    serde_json::from_value(value).map_err(|e| VideoCallError::Response {
        call: name.to_string(),
        message: e.to_string(),
    })
}

impl Backend {
    /// Tracks the markers of `markers` in `video` seen by `camera` and writes one track file per object
    /// into `out` (all or nothing). `options`: the tracker's options (`max_reprojection_px`,
    /// `smoothing_window`, `known_objects`, ...; see `knowdemo_bridge.track.OPTIONS`).
    pub fn track_video(
        &self,
        video: &std::path::Path,
        camera: &std::path::Path,
        markers: &std::path::Path,
        out: &std::path::Path,
        options: serde_json::Value,
    ) -> Result<TrackResponse, VideoCallError> {
        let request = serde_json::json!({
            "video": video, "camera": camera, "markers": markers, "out": out, "options": options,
        });
        parse(
            "track.track",
            call(self, "track.track", "track", "track", &request)?,
        )
    }

    /// Calibrates the camera from a checkerboard video (`inner_corners` = [columns, rows] of inner corners,
    /// `square_m` the square's edge) and writes the camera file `out`; returns the camera document.
    pub fn calibrate_camera(
        &self,
        video: &std::path::Path,
        inner_corners: [u32; 2],
        square_m: f64,
        out: &std::path::Path,
    ) -> Result<serde_json::Value, VideoCallError> {
        let request = serde_json::json!({
            "video": video,
            "board": {"inner_corners": inner_corners, "square_m": square_m},
            "out": out,
        });
        let mut v = call(
            self,
            "calibrate.calibrate",
            "calibrate",
            "calibrate_request",
            &request,
        )?;
        v.get_mut("camera")
            .map(serde_json::Value::take)
            .ok_or_else(|| VideoCallError::Response {
                call: "calibrate.calibrate".into(),
                message: "no `camera` field".into(),
            })
    }

    /// Samples frames of a video as JPEG data URLs with their times.
    pub fn sample_frames(&self, request: &FrameRequest) -> Result<FrameResponse, VideoCallError> {
        let value = serde_json::to_value(request).map_err(|e| VideoCallError::Response {
            call: "frames.sample".into(),
            message: e.to_string(),
        })?;
        parse(
            "frames.sample",
            call(self, "frames.sample", "frames", "sample", &value)?,
        )
    }
}
