//! The streaming, atomic episode writer ([`EpisodeWriter`]) and [`write_episode`] (see the module
//! documentation of [`super`] for the file layout and atomicity).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::foxglove::{self, time_ns};
use super::image_codec::ImageFormat;
use super::reader::read_summary;
use super::{io_err, mcap_err, partial_path, EpisodeSummary, FORMAT, FORMAT_WRIST};
use crate::dataset::episode::{frame_issues, Episode, EpisodeHeader, Frame, Issue, TCP_FRAME_ID};
use crate::dataset::{schema, DatasetError};

/// The channel ids of the episode's topics.
#[derive(Debug, Clone, Copy)]
struct Channels {
    joint_states: u16,
    scene_joint_states: u16,
    tf: u16,
    tcp_pose: u16,
    actions: u16,
    image: u16,
    calibration: u16,
    /// `/wrist/image` and `/wrist/calibration`, in an episode with a wrist camera.
    wrist: Option<(u16, u16)>,
}

/// Streams one episode into an MCAP file that appears atomically under its final name on
/// [`finish`](Self::finish). Frames are checked as they come; the first invalid frame aborts the episode.
pub struct EpisodeWriter {
    final_path: PathBuf,
    partial_path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: Channels,
    header: EpisodeHeader,
    previous: Option<Frame>,
    frames: u64,
    first_time_s: f64,
    sequence: u32,
    image_format: ImageFormat,
}

fn to_json_string<T: serde::Serialize>(
    value: &T,
    path: &Path,
    what: &str,
) -> Result<String, DatasetError> {
    serde_json::to_string(value).map_err(|e| DatasetError::Malformed {
        path: path.to_path_buf(),
        reason: format!("cannot serialise {what}: {e}"),
    })
}

impl EpisodeWriter {
    /// Starts an episode at `final_path` (which must not exist yet is not required: an existing file is
    /// replaced atomically on finish). Checks the header first; nothing is created if it is invalid.
    ///
    /// Errors: [`DatasetError::InvalidEpisode`] (every header issue), [`DatasetError::Io`],
    /// [`DatasetError::Mcap`].
    pub fn create(final_path: &Path, header: EpisodeHeader) -> Result<Self, DatasetError> {
        let issues = header.issues();
        if !issues.is_empty() {
            return Err(DatasetError::InvalidEpisode {
                path: final_path.to_path_buf(),
                issues,
            });
        }
        let partial_path = partial_path(final_path);
        let file = File::create(&partial_path).map_err(io_err(&partial_path))?;
        let mut this = Self {
            final_path: final_path.to_path_buf(),
            partial_path,
            writer: None,
            channels: Channels {
                joint_states: 0,
                scene_joint_states: 0,
                tf: 0,
                tcp_pose: 0,
                actions: 0,
                image: 0,
                calibration: 0,
                wrist: None,
            },
            header,
            previous: None,
            frames: 0,
            first_time_s: 0.0,
            sequence: 0,
            image_format: ImageFormat::default(),
        };
        // From here on, dropping `this` on an error removes the partial file.
        let path = this.partial_path.clone();
        let options = mcap::WriteOptions::new().compression_threads(0).profile("");
        let mut writer = options
            .create(BufWriter::new(file))
            .map_err(mcap_err(&path))?;
        let mut ids = BTreeMap::new();
        for name in schema::ALL {
            let Some(text) = schema::schema_text(name) else {
                continue;
            };
            let id = writer
                .add_schema(name, "jsonschema", text.as_bytes())
                .map_err(mcap_err(&path))?;
            ids.insert(name, id);
        }
        let mut channel = |topic: &str, schema_name: &str| -> Result<u16, DatasetError> {
            let schema_id = ids.get(schema_name).copied().unwrap_or(0);
            writer
                .add_channel(schema_id, topic, "json", &BTreeMap::new())
                .map_err(mcap_err(&path))
        };
        this.channels = Channels {
            joint_states: channel(schema::TOPIC_JOINT_STATES, schema::JOINT_STATES)?,
            scene_joint_states: channel(schema::TOPIC_SCENE_JOINT_STATES, schema::JOINT_STATES)?,
            tf: channel(schema::TOPIC_TF, schema::FRAME_TRANSFORM)?,
            tcp_pose: channel(schema::TOPIC_TCP_POSE, schema::POSE_IN_FRAME)?,
            actions: channel(schema::TOPIC_ACTIONS, schema::ACTION)?,
            image: channel(schema::TOPIC_IMAGE, schema::COMPRESSED_IMAGE)?,
            calibration: channel(schema::TOPIC_CALIBRATION, schema::CAMERA_CALIBRATION)?,
            wrist: None,
        };
        if this.header.wrist_camera.is_some() {
            this.channels.wrist = Some((
                channel(schema::TOPIC_WRIST_IMAGE, schema::COMPRESSED_IMAGE)?,
                channel(schema::TOPIC_WRIST_CALIBRATION, schema::CAMERA_CALIBRATION)?,
            ));
        }
        let h = &this.header;
        let mode = h.labels.mode().id();
        let records = [
            ("task", vec![("instruction", h.task.clone())]),
            (
                "labels",
                vec![
                    ("json", to_json_string(&h.labels, &path, "labels")?),
                    ("mode", mode),
                ],
            ),
            (
                "knowledge",
                vec![("json", to_json_string(&h.knowledge, &path, "knowledge")?)],
            ),
            (
                "bindings",
                vec![("json", to_json_string(&h.bindings, &path, "bindings")?)],
            ),
        ];
        for (name, entries) in records {
            let metadata = mcap::records::Metadata {
                name: name.to_owned(),
                metadata: entries
                    .into_iter()
                    .map(|(k, v)| (k.to_owned(), v))
                    .collect(),
            };
            writer.write_metadata(&metadata).map_err(mcap_err(&path))?;
        }
        this.writer = Some(writer);
        Ok(this)
    }

    /// Stores images in `format` (default [`ImageFormat::Jpeg`]).
    pub fn with_image_format(mut self, format: ImageFormat) -> Self {
        self.image_format = format;
        self
    }

    /// The path the episode will have once finished.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn send(&mut self, channel: u16, t_ns: u64, message: &Value) -> Result<(), DatasetError> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(DatasetError::WriterFailed {
                path: self.final_path.clone(),
            });
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let data = message.to_string();
        writer
            .write_to_known_channel(&header, data.as_bytes())
            .map_err(mcap_err(&self.partial_path))
    }

    /// Appends one frame. On an invalid frame or a write error the episode is aborted: the partial file is
    /// removed and every later call fails with [`DatasetError::WriterFailed`].
    ///
    /// Errors: [`DatasetError::InvalidEpisode`] (the frame's issues, paths `frames[i]...`),
    /// [`DatasetError::Mcap`], [`DatasetError::WriterFailed`].
    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), DatasetError> {
        if self.writer.is_none() {
            return Err(DatasetError::WriterFailed {
                path: self.final_path.clone(),
            });
        }
        let index = usize::try_from(self.frames).unwrap_or(usize::MAX);
        let issues = frame_issues(&self.header, index, frame, self.previous.as_ref());
        if !issues.is_empty() {
            self.abort();
            return Err(DatasetError::InvalidEpisode {
                path: self.final_path.clone(),
                issues,
            });
        }
        let result = self.write_messages(frame);
        if result.is_err() {
            self.abort();
            return result;
        }
        if self.frames == 0 {
            self.first_time_s = frame.time_s;
        }
        self.frames += 1;
        // Keep only what the next frame's checks need (time and entity ids), not the image.
        self.previous = Some(Frame {
            image: None,
            wrist_image: None,
            ..frame.clone()
        });
        Ok(())
    }

    fn write_messages(&mut self, frame: &Frame) -> Result<(), DatasetError> {
        let t = time_ns(frame.time_s);
        let c = self.channels;
        self.send(c.joint_states, t, &foxglove::encode_joint_states(t, frame))?;
        if !frame.scene_joint_positions.is_empty() {
            let message = foxglove::encode_scene_joint_states(t, frame);
            self.send(c.scene_joint_states, t, &message)?;
        }
        if self.frames == 0 {
            let camera = self.header.camera.clone();
            let message =
                foxglove::encode_transform(t, &camera.frame_id, &camera.world_from_camera);
            self.send(c.tf, t, &message)?;
        }
        let tcp = foxglove::encode_transform(t, TCP_FRAME_ID, &frame.world_from_tcp);
        self.send(c.tf, t, &tcp)?;
        if let Some(wrist) = &self.header.wrist_camera {
            let pose = wrist.world_from_camera(&frame.world_from_tcp);
            let message = foxglove::encode_transform(t, &wrist.frame_id, &pose);
            self.send(c.tf, t, &message)?;
        }
        for (id, pose) in &frame.world_from_objects {
            self.send(c.tf, t, &foxglove::encode_transform(t, id, pose))?;
        }
        let pose = foxglove::encode_tcp_pose(t, &frame.world_from_tcp);
        self.send(c.tcp_pose, t, &pose)?;
        self.send(c.actions, t, &foxglove::encode_action(t, &frame.action))?;
        if let Some(image) = &frame.image {
            let camera = &self.header.camera;
            let message = foxglove::encode_image(t, &camera.frame_id, image, self.image_format)
                .map_err(|reason| DatasetError::Malformed {
                    path: self.final_path.clone(),
                    reason: format!("image of the frame at {} s: {reason}", frame.time_s),
                })?;
            let calibration = foxglove::encode_calibration(t, camera);
            self.send(c.image, t, &message)?;
            self.send(c.calibration, t, &calibration)?;
        }
        if let (Some(image), Some(wrist), Some((image_channel, calibration_channel))) =
            (&frame.wrist_image, &self.header.wrist_camera, c.wrist)
        {
            let message = foxglove::encode_image(t, &wrist.frame_id, image, self.image_format)
                .map_err(|reason| DatasetError::Malformed {
                    path: self.final_path.clone(),
                    reason: format!("wrist image of the frame at {} s: {reason}", frame.time_s),
                })?;
            let calibration =
                foxglove::encode_calibration(t, &wrist.calibration_at(&frame.world_from_tcp));
            self.send(image_channel, t, &message)?;
            self.send(calibration_channel, t, &calibration)?;
        }
        Ok(())
    }

    /// Drops the MCAP writer and removes the partial file (best effort).
    fn abort(&mut self) {
        if let Some(writer) = self.writer.take() {
            drop(writer);
        }
        let _ = std::fs::remove_file(&self.partial_path);
    }

    /// Finishes the file, fsyncs it and renames it to its final name.
    ///
    /// Errors: [`DatasetError::InvalidEpisode`] for an episode without frames, [`DatasetError::Io`],
    /// [`DatasetError::Mcap`], [`DatasetError::WriterFailed`] after an earlier failure. On error the partial
    /// file is removed and the final name is untouched.
    pub fn finish(mut self) -> Result<EpisodeSummary, DatasetError> {
        let result = self.finish_inner();
        if result.is_err() {
            self.abort();
        }
        result
    }

    fn finish_inner(&mut self) -> Result<EpisodeSummary, DatasetError> {
        if self.frames == 0 {
            return Err(DatasetError::InvalidEpisode {
                path: self.final_path.clone(),
                issues: vec![Issue {
                    path: "frames".into(),
                    reason: "no frames".into(),
                }],
            });
        }
        let last_time_s = self
            .previous
            .as_ref()
            .map_or(self.first_time_s, |f| f.time_s);
        let duration_s = last_time_s - self.first_time_s;
        let path = self.partial_path.clone();
        let camera = to_json_string(&self.header.camera, &path, "camera")?;
        let mode = self.header.labels.mode().id();
        let wrist = match &self.header.wrist_camera {
            Some(wrist) => Some(to_json_string(wrist, &path, "wrist camera")?),
            None => None,
        };
        let Some(mut writer) = self.writer.take() else {
            return Err(DatasetError::WriterFailed {
                path: self.final_path.clone(),
            });
        };
        let metadata = mcap::records::Metadata {
            name: "episode".into(),
            metadata: [
                (
                    "format",
                    if wrist.is_some() {
                        FORMAT_WRIST
                    } else {
                        FORMAT
                    }
                    .to_owned(),
                ),
                ("rate_hz", self.header.rate_hz.to_string()),
                ("camera", camera),
                ("frames", self.frames.to_string()),
                ("duration_s", duration_s.to_string()),
                ("mode", mode),
            ]
            .into_iter()
            .chain(wrist.map(|w| ("wrist_camera", w)))
            .map(|(k, v)| (k.to_owned(), v))
            .collect(),
        };
        writer.write_metadata(&metadata).map_err(mcap_err(&path))?;
        writer.finish().map_err(mcap_err(&path))?;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| DatasetError::Io {
                path: path.clone(),
                source: e.into_error(),
            })?;
        file.sync_all().map_err(io_err(&path))?;
        drop(file);
        std::fs::rename(&path, &self.final_path).map_err(io_err(&self.final_path))?;
        if let Some(dir) = self.final_path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            // Persist the rename; a directory that cannot be opened for fsync is not an error.
            if let Ok(handle) = File::open(dir) {
                let _ = handle.sync_all();
            }
        }
        read_summary(&self.final_path)
    }
}

impl Drop for EpisodeWriter {
    fn drop(&mut self) {
        if self.writer.is_some() {
            self.abort();
        }
    }
}

/// Writes a whole episode atomically to `path` (see the module docs). Every issue of the episode is reported
/// at once, before anything is created.
///
/// Errors: as [`EpisodeWriter::create`], [`EpisodeWriter::write_frame`] and [`EpisodeWriter::finish`].
pub fn write_episode(path: &Path, episode: &Episode) -> Result<EpisodeSummary, DatasetError> {
    write_episode_as(path, episode, ImageFormat::default())
}

/// [`write_episode`] with images stored in `format`.
pub fn write_episode_as(
    path: &Path,
    episode: &Episode,
    format: ImageFormat,
) -> Result<EpisodeSummary, DatasetError> {
    let issues = episode.issues();
    if !issues.is_empty() {
        return Err(DatasetError::InvalidEpisode {
            path: path.to_path_buf(),
            issues,
        });
    }
    let mut writer = EpisodeWriter::create(path, episode.header())?.with_image_format(format);
    for frame in &episode.frames {
        writer.write_frame(frame)?;
    }
    writer.finish()
}
