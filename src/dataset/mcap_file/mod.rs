//! Episodes as MCAP files: an atomic, streaming writer ([`writer`]), two readers (the summary only, or
//! everything: [`reader`]), the channels' JSON messages ([`foxglove`]) and the image compression
//! ([`image_codec`]). Readers also take the `foxglove.RawImage` (`rgb8`) images of earlier episodes.
//!
//! Layout of one file (message encoding `json`, schema encoding `jsonschema`, zstd chunks):
//!
//! | topic | schema | messages |
//! |---|---|---|
//! | `/joint_states` | `foxglove.JointStates` | one per frame (7 arm joints + `panda_gripper_width`) |
//! | `/scene/joint_states` | `foxglove.JointStates` | one per frame in a scene with articulated joints: each named `<entity>/<joint>`, positions only |
//! | `/tf` | `foxglove.FrameTransform` | per frame: `world -> panda_hand_tcp` and `world -> <entity id>` for every object; `world -> camera` once |
//! | `/tcp_pose` | `foxglove.PoseInFrame` | one per frame (frame `world`) |
//! | `/actions` | `knowdemo.Action` | one per frame |
//! | `/camera/image` | `foxglove.CompressedImage` | one per frame with an image (JPEG by default, or PNG: [`ImageFormat`]; base64) |
//! | `/camera/calibration` | `foxglove.CameraCalibration` | one per image |
//! | `/wrist/image` | `foxglove.CompressedImage` | with a wrist camera: one per frame with a wrist image (frame id `wrist`) |
//! | `/wrist/calibration` | `foxglove.CameraCalibration` | with a wrist camera: one per wrist image |
//!
//! With a wrist camera ([`WristCamera`](crate::dataset::WristCamera)), `/tf` also holds `world -> wrist`
//! per frame (the camera's pose at that frame's TCP pose), after `world -> panda_hand_tcp`.
//!
//! Metadata records: `task` (`instruction`), `labels` (`json`, `mode`), `knowledge` (`json`), `bindings`
//! (`json`) and `episode` (`format`, `rate_hz`, `camera` JSON, `frames`, `duration_s`, `mode`, and with a
//! wrist camera `wrist_camera` JSON: frame id, intrinsics, `tcp_from_camera`). `format` is [`FORMAT`]
//! without a wrist camera, [`FORMAT_WRIST`] with one; readers take both.
//! Message log times are the frame times in nanoseconds since the episode start.
//!
//! Atomicity: the writer writes `.<name>.partial` in the target directory, fsyncs it, renames it to the final
//! name and fsyncs the directory. Until [`EpisodeWriter::finish`] succeeds the final name does not exist; on
//! any error, or when the writer is dropped unfinished, the partial file is removed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::DatasetError;

mod foxglove;
pub mod image_codec;
mod reader;
mod writer;

pub use image_codec::{ImageFormat, JPEG_QUALITY};
pub use reader::{
    read_episode, read_episode_stored_camera_images, read_episode_stored_images, read_summary,
    StoredCameraImages, StoredImage,
};
pub use writer::{write_episode, write_episode_as, EpisodeWriter};

/// Value of the `episode.format` metadata key of an episode with the fixed camera only (the first
/// format, which earlier versions wrote and read).
pub const FORMAT: &str = "knowdemo.episode/1";
/// Value of the `episode.format` metadata key of an episode that also records the wrist camera: a reader
/// of [`FORMAT`] alone would take the wrist camera's `/tf` frames for an object's, so it refuses these.
pub const FORMAT_WRIST: &str = "knowdemo.episode/2";

/// What a finished episode file holds, without its frames (read from the metadata and the summary).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeSummary {
    /// The file's path.
    pub path: PathBuf,
    /// The task instruction.
    pub task: String,
    /// The verified labels.
    pub labels: super::ExecutionLabels,
    /// The execution mode id (`ExecutionMode::id`).
    pub mode: String,
    /// Number of frames.
    pub frames: u64,
    /// Last frame time minus first, seconds.
    pub duration_s: f64,
    /// Dataset rate, frames per second.
    pub rate_hz: f64,
    /// File size, bytes.
    pub size_bytes: u64,
    /// Messages per topic (from the summary's statistics).
    pub message_counts: BTreeMap<String, u64>,
    /// Schema name per topic.
    pub schemas: BTreeMap<String, String>,
}

pub use crate::fsutil::partial_path;

/// True for the writer's temporary files (`.<name>.partial`), which readers skip.
pub fn is_partial_name(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".partial")
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn mcap_err(path: &Path) -> impl FnOnce(mcap::McapError) -> DatasetError + '_ {
    move |source| DatasetError::Mcap {
        path: path.to_path_buf(),
        source,
    }
}
