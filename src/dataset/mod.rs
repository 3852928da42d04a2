//! Demonstration records: MCAP episodes and dataset exports.
//!
//! - [`episode`]: the [`Episode`] record (task instruction, [`ExecutionLabels`], knowledge, bindings, the
//!   fixed camera and optionally the [`WristCamera`], per-frame streams) and its checks.
//! - [`mcap_file`]: one episode as an MCAP file with Foxglove's JSON schemas, written atomically
//!   ([`EpisodeWriter`], [`write_episode`]) and read back ([`read_summary`], [`read_episode`]).
//! - [`index`]: a dataset directory (`DIR/episodes/*.mcap` + `DIR/index.jsonl`): adding episodes, listing
//!   them with their labels, selecting by execution mode.
//! - [`journal`]: a generation run's identity (`DIR/run.json`) and its journal of finished attempts
//!   (`DIR/journal.jsonl`), which resume and merge read.
//! - [`schema`]: the channels' JSON schemas and topic names.
//! - [`cameras`]: the cameras an episode records by name (`front`, `wrist`), `--cameras` lists.

use std::path::PathBuf;

pub mod cameras;
pub mod episode;
pub mod index;
pub mod journal;
pub mod mcap_file;
pub mod merge;
pub mod sample;
pub mod schema;

pub use cameras::{parse_cameras, CameraSet};
pub use episode::{
    actions_from_poses, Action, CameraCalibration, Episode, EpisodeHeader, ExecutionLabels,
    ExecutionMode, Frame, Intrinsics, Issue, RgbImage, SubtaskLabel, WristCamera, WRIST_FRAME_ID,
};
pub use index::{
    attempt_file, failed_attempt_file, list_episodes, mode_counts, select_by_mode, DatasetWriter,
    EpisodeEntry,
};
pub use mcap_file::{
    read_episode, read_episode_stored_camera_images, read_episode_stored_images, read_summary,
    write_episode, write_episode_as, EpisodeSummary, EpisodeWriter, ImageFormat,
    StoredCameraImages, StoredImage,
};

fn list_issues(issues: &[Issue]) -> String {
    issues
        .iter()
        .map(Issue::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// Errors of the dataset module. Every variant names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The episode (or a frame of it) does not validate; every issue found, with its JSON path.
    #[error("{}: invalid episode: {}", path.display(), list_issues(issues))]
    InvalidEpisode {
        /// The episode's (final) path.
        path: PathBuf,
        /// The problems, located by JSON path.
        issues: Vec<Issue>,
    },
    /// A file-system operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library failed to read or write the file.
    #[error("{}: MCAP: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: mcap::McapError,
    },
    /// A metadata record the episode format requires is absent.
    #[error("{}: metadata record `{name}` is missing", path.display())]
    MissingMetadata {
        /// The file.
        path: PathBuf,
        /// The record's name (`task`, `labels`, `knowledge`, `bindings`, `episode`).
        name: String,
    },
    /// A metadata value is missing or does not parse.
    #[error("{}: metadata `{name}.{key}`: {reason}", path.display())]
    BadMetadata {
        /// The file.
        path: PathBuf,
        /// The record's name.
        name: String,
        /// The key inside the record.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A message does not hold what its schema says.
    #[error("{}: message {sequence} on `{topic}`: {reason}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// The message's sequence number.
        sequence: u32,
        /// What is wrong.
        reason: String,
    },
    /// The file is not a finished episode (no summary, inconsistent counts) or a value cannot be encoded.
    #[error("{}: {reason}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// Some episode files of a dataset directory cannot be read; every one of them.
    #[error("{}: {} unreadable episode file(s): {}", dir.display(), errors.len(), errors.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Unreadable {
        /// The dataset directory.
        dir: PathBuf,
        /// One error per unreadable file.
        errors: Vec<DatasetError>,
    },
    /// The writer was used after an earlier error aborted the episode.
    #[error("{}: the episode writer failed earlier; the episode was discarded", path.display())]
    WriterFailed {
        /// The episode's final path.
        path: PathBuf,
    },
}
