//! Episodes as MCAP files: an atomic, streaming writer and two readers (the summary only, or everything).
//!
//! Layout of one file (message encoding `json`, schema encoding `jsonschema`, zstd chunks):
//!
//! | topic | schema | messages |
//! |---|---|---|
//! | `/joint_states` | `foxglove.JointStates` | one per frame (7 arm joints + `panda_gripper_width`) |
//! | `/tf` | `foxglove.FrameTransform` | per frame: `world -> panda_hand_tcp` and `world -> <entity id>` for every object; `world -> camera` once |
//! | `/tcp_pose` | `foxglove.PoseInFrame` | one per frame (frame `world`) |
//! | `/actions` | `knowdemo.Action` | one per frame |
//! | `/camera/image` | `foxglove.RawImage` | one per frame with an image (`rgb8`, base64) |
//! | `/camera/calibration` | `foxglove.CameraCalibration` | one per image |
//!
//! Metadata records: `task` (`instruction`), `labels` (`json`, `mode`), `knowledge` (`json`), `bindings`
//! (`json`) and `episode` (`format`, `rate_hz`, `camera` JSON, `frames`, `duration_s`, `mode`).
//! Message log times are the frame times in nanoseconds since the episode start.
//!
//! Atomicity: the writer writes `.<name>.partial` in the target directory, fsyncs it, renames it to the final
//! name and fsyncs the directory. Until [`EpisodeWriter::finish`] succeeds the final name does not exist; on
//! any error, or when the writer is dropped unfinished, the partial file is removed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};

use super::episode::{
    frame_issues, Action, CameraCalibration, Episode, EpisodeHeader, Frame, Issue, RgbImage,
    ARM_JOINT_NAMES, GRIPPER_JOINT_NAME, TCP_FRAME_ID, WORLD_FRAME_ID,
};
use super::{base64, schema, DatasetError};

/// Value of the `episode.format` metadata key written by this version.
pub const FORMAT: &str = "knowdemo.episode/1";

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

#[derive(Debug, Clone, Copy)]
struct Channels {
    joint_states: u16,
    tf: u16,
    tcp_pose: u16,
    actions: u16,
    image: u16,
    calibration: u16,
}

pub use crate::fsutil::partial_path;

/// True for the writer's temporary files (`.<name>.partial`), which readers skip.
pub fn is_partial_name(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".partial")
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

fn time_ns(time_s: f64) -> u64 {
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

fn transform(t_ns: u64, child: &str, pose: &Isometry3<f64>) -> Value {
    json!({
        "timestamp": stamp(t_ns),
        "parent_frame_id": WORLD_FRAME_ID,
        "child_frame_id": child,
        "translation": vec3(&pose.translation.vector),
        "rotation": quat(&pose.rotation),
    })
}

fn calibration_message(t_ns: u64, camera: &CameraCalibration) -> Value {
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
                tf: 0,
                tcp_pose: 0,
                actions: 0,
                image: 0,
                calibration: 0,
            },
            header,
            previous: None,
            frames: 0,
            first_time_s: 0.0,
            sequence: 0,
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
            tf: channel(schema::TOPIC_TF, schema::FRAME_TRANSFORM)?,
            tcp_pose: channel(schema::TOPIC_TCP_POSE, schema::POSE_IN_FRAME)?,
            actions: channel(schema::TOPIC_ACTIONS, schema::ACTION)?,
            image: channel(schema::TOPIC_IMAGE, schema::RAW_IMAGE)?,
            calibration: channel(schema::TOPIC_CALIBRATION, schema::CAMERA_CALIBRATION)?,
        };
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
            ..frame.clone()
        });
        Ok(())
    }

    fn write_messages(&mut self, frame: &Frame) -> Result<(), DatasetError> {
        let t = time_ns(frame.time_s);
        let c = self.channels;
        let mut joints: Vec<Value> = ARM_JOINT_NAMES
            .iter()
            .zip(frame.joint_positions_rad.iter().zip(frame.joint_velocities_rad_s.iter()))
            .map(|(name, (q, v))| json!({"name": name, "position": q, "velocity": v, "effort": null}))
            .collect();
        joints.push(json!({
            "name": GRIPPER_JOINT_NAME,
            "position": frame.gripper_width_m,
            "velocity": frame.gripper_velocity_m_s,
            "effort": null,
        }));
        self.send(
            c.joint_states,
            t,
            &json!({"timestamp": stamp(t), "joints": joints}),
        )?;
        if self.frames == 0 {
            let camera = self.header.camera.clone();
            self.send(
                c.tf,
                t,
                &transform(t, &camera.frame_id, &camera.world_from_camera),
            )?;
        }
        self.send(c.tf, t, &transform(t, TCP_FRAME_ID, &frame.world_from_tcp))?;
        for (id, pose) in &frame.world_from_objects {
            self.send(c.tf, t, &transform(t, id, pose))?;
        }
        let tcp = &frame.world_from_tcp;
        let pose = json!({
            "timestamp": stamp(t),
            "frame_id": WORLD_FRAME_ID,
            "pose": {"position": vec3(&tcp.translation.vector), "orientation": quat(&tcp.rotation)},
        });
        self.send(c.tcp_pose, t, &pose)?;
        let a = &frame.action;
        let action = json!({
            "timestamp": stamp(t),
            "frame_id": WORLD_FRAME_ID,
            "translation": vec3(&a.translation_m),
            "rotation_vector": vec3(&a.rotation_vector_rad),
            "gripper": u8::from(a.gripper_close),
        });
        self.send(c.actions, t, &action)?;
        if let Some(image) = &frame.image {
            let camera = &self.header.camera;
            let message = json!({
                "timestamp": stamp(t),
                "frame_id": camera.frame_id,
                "width": image.width,
                "height": image.height,
                "encoding": "rgb8",
                "step": u64::from(image.width) * 3,
                "data": base64::encode(&image.data),
            });
            let calibration = calibration_message(t, camera);
            self.send(c.image, t, &message)?;
            self.send(c.calibration, t, &calibration)?;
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
        let Some(mut writer) = self.writer.take() else {
            return Err(DatasetError::WriterFailed {
                path: self.final_path.clone(),
            });
        };
        let metadata = mcap::records::Metadata {
            name: "episode".into(),
            metadata: [
                ("format", FORMAT.to_owned()),
                ("rate_hz", self.header.rate_hz.to_string()),
                ("camera", camera),
                ("frames", self.frames.to_string()),
                ("duration_s", duration_s.to_string()),
                ("mode", mode),
            ]
            .into_iter()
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
    let issues = episode.issues();
    if !issues.is_empty() {
        return Err(DatasetError::InvalidEpisode {
            path: path.to_path_buf(),
            issues,
        });
    }
    let mut writer = EpisodeWriter::create(path, episode.header())?;
    for frame in &episode.frames {
        writer.write_frame(frame)?;
    }
    writer.finish()
}

// ---------------------------------------------------------------------------------------------------------
// Reading

fn read_summary_section(
    path: &Path,
    file: &mut File,
    size: u64,
) -> Result<mcap::Summary, DatasetError> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_err(path))? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n)).map_err(io_err(path))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(io_err(path))?;
                reader.notify_seeked(pos);
            }
        }
    }
    reader.finish().ok_or_else(|| DatasetError::Malformed {
        path: path.to_path_buf(),
        reason: "no summary section (not written by a finished writer)".into(),
    })
}

fn read_metadata_records(
    path: &Path,
    file: &mut File,
    summary: &mcap::Summary,
) -> Result<MetadataRecords, DatasetError> {
    let mut records = BTreeMap::new();
    for index in &summary.metadata_indexes {
        let length = usize::try_from(index.length).map_err(|_| DatasetError::Malformed {
            path: path.to_path_buf(),
            reason: format!("metadata `{}` too long", index.name),
        })?;
        let mut buf = vec![0u8; length];
        file.seek(SeekFrom::Start(index.offset))
            .map_err(io_err(path))?;
        file.read_exact(&mut buf).map_err(io_err(path))?;
        let mut linear = mcap::read::LinearReader::sans_magic(&buf);
        match linear.next() {
            Some(Ok(mcap::records::Record::Metadata(m))) => {
                records.insert(m.name, m.metadata);
            }
            Some(Err(source)) => {
                return Err(DatasetError::Mcap {
                    path: path.to_path_buf(),
                    source,
                })
            }
            _ => {
                return Err(DatasetError::Malformed {
                    path: path.to_path_buf(),
                    reason: format!(
                        "metadata index `{}` does not point at a metadata record",
                        index.name
                    ),
                })
            }
        }
    }
    Ok(records)
}

fn meta<'a>(
    path: &Path,
    records: &'a MetadataRecords,
    name: &str,
    key: &str,
) -> Result<&'a str, DatasetError> {
    let Some(record) = records.get(name) else {
        return Err(DatasetError::MissingMetadata {
            path: path.to_path_buf(),
            name: name.into(),
        });
    };
    record
        .get(key)
        .map(String::as_str)
        .ok_or_else(|| DatasetError::BadMetadata {
            path: path.to_path_buf(),
            name: name.into(),
            key: key.into(),
            reason: "missing".into(),
        })
}

fn meta_parse<T: std::str::FromStr>(
    path: &Path,
    records: &MetadataRecords,
    name: &str,
    key: &str,
) -> Result<T, DatasetError>
where
    T::Err: std::fmt::Display,
{
    let text = meta(path, records, name, key)?;
    text.parse().map_err(|e: T::Err| DatasetError::BadMetadata {
        path: path.to_path_buf(),
        name: name.into(),
        key: key.into(),
        reason: e.to_string(),
    })
}

fn meta_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    records: &MetadataRecords,
    name: &str,
    key: &str,
) -> Result<T, DatasetError> {
    let text = meta(path, records, name, key)?;
    serde_json::from_str(text).map_err(|e| DatasetError::BadMetadata {
        path: path.to_path_buf(),
        name: name.into(),
        key: key.into(),
        reason: e.to_string(),
    })
}

/// Reads an episode's metadata and summary (the file's tail only; frames are not read).
///
/// Errors: [`DatasetError::Io`], [`DatasetError::Mcap`], [`DatasetError::Malformed`] (no summary),
/// [`DatasetError::MissingMetadata`] / [`DatasetError::BadMetadata`] naming the record and key.
pub fn read_summary(path: &Path) -> Result<EpisodeSummary, DatasetError> {
    Ok(read_summary_and_metadata(path)?.0)
}

type MetadataRecords = BTreeMap<String, BTreeMap<String, String>>;

fn read_summary_and_metadata(
    path: &Path,
) -> Result<(EpisodeSummary, MetadataRecords), DatasetError> {
    let mut file = File::open(path).map_err(io_err(path))?;
    let size = file.metadata().map_err(io_err(path))?.len();
    let summary = read_summary_section(path, &mut file, size)?;
    let records = read_metadata_records(path, &mut file, &summary)?;
    let format = meta(path, &records, "episode", "format")?;
    if format != FORMAT {
        return Err(DatasetError::BadMetadata {
            path: path.to_path_buf(),
            name: "episode".into(),
            key: "format".into(),
            reason: format!("`{format}`, expected `{FORMAT}`"),
        });
    }
    let labels: super::ExecutionLabels = meta_json(path, &records, "labels", "json")?;
    let mut message_counts = BTreeMap::new();
    let mut schemas = BTreeMap::new();
    let counts = summary.stats.as_ref().map(|s| &s.channel_message_counts);
    for (id, channel) in &summary.channels {
        let count = counts.and_then(|c| c.get(id)).copied().unwrap_or(0);
        *message_counts.entry(channel.topic.clone()).or_insert(0) += count;
        if let Some(s) = &channel.schema {
            schemas.insert(channel.topic.clone(), s.name.clone());
        }
    }
    let summary = EpisodeSummary {
        path: path.to_path_buf(),
        task: meta(path, &records, "task", "instruction")?.to_owned(),
        mode: labels.mode().id(),
        labels,
        frames: meta_parse(path, &records, "episode", "frames")?,
        duration_s: meta_parse(path, &records, "episode", "duration_s")?,
        rate_hz: meta_parse(path, &records, "episode", "rate_hz")?,
        size_bytes: size,
        message_counts,
        schemas,
    };
    Ok((summary, records))
}

struct MessageError<'a> {
    path: &'a Path,
    topic: &'a str,
    sequence: u32,
}

impl MessageError<'_> {
    fn err(&self, reason: impl Into<String>) -> DatasetError {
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

/// Reads a whole episode back (frames included). Times come back rounded to the nanosecond.
///
/// Errors: as [`read_summary`], plus [`DatasetError::BadMessage`] naming the topic and sequence number.
pub fn read_episode(path: &Path) -> Result<Episode, DatasetError> {
    let (summary, records) = read_summary_and_metadata(path)?;
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let camera: CameraCalibration = meta_json(path, &records, "episode", "camera")?;
    let knowledge: Value = meta_json(path, &records, "knowledge", "json")?;
    let bindings: Value = meta_json(path, &records, "bindings", "json")?;

    let mut frames: BTreeMap<u64, Frame> = BTreeMap::new();
    let blank = |t: u64| Frame {
        time_s: t as f64 * 1e-9,
        joint_positions_rad: [0.0; 7],
        joint_velocities_rad_s: [0.0; 7],
        gripper_width_m: 0.0,
        gripper_velocity_m_s: 0.0,
        world_from_tcp: Isometry3::identity(),
        world_from_objects: BTreeMap::new(),
        action: Action {
            translation_m: Vector3::zeros(),
            rotation_vector_rad: Vector3::zeros(),
            gripper_close: false,
        },
        image: None,
    };
    let stream = mcap::MessageStream::new(&bytes).map_err(mcap_err(path))?;
    for message in stream {
        let message = message.map_err(mcap_err(path))?;
        let topic = message.channel.topic.as_str();
        let ctx = MessageError {
            path,
            topic,
            sequence: message.sequence,
        };
        let value: Value =
            serde_json::from_slice(&message.data).map_err(|e| ctx.err(format!("not JSON: {e}")))?;
        let t = message.log_time;
        let frame = frames.entry(t).or_insert_with(|| blank(t));
        match topic {
            schema::TOPIC_JOINT_STATES => {
                let joints = value
                    .get("joints")
                    .and_then(Value::as_array)
                    .ok_or_else(|| ctx.err("missing array `joints`"))?;
                for (i, joint) in joints.iter().enumerate() {
                    let position = ctx.num(joint, "position")?;
                    let velocity = ctx.num(joint, "velocity")?;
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
                        return Err(ctx.err(format!("{} joints, expected 8", joints.len())));
                    }
                }
            }
            schema::TOPIC_TF => {
                let child = value
                    .get("child_frame_id")
                    .and_then(Value::as_str)
                    .ok_or_else(|| ctx.err("missing `child_frame_id`"))?;
                let pose = ctx.pose(&value, "translation", "rotation")?;
                if child == TCP_FRAME_ID || child == camera.frame_id {
                    // The TCP comes from /tcp_pose; the camera from the metadata.
                } else {
                    frame.world_from_objects.insert(child.to_owned(), pose);
                }
            }
            schema::TOPIC_TCP_POSE => {
                frame.world_from_tcp = ctx.pose(&value, "pose.position", "pose.orientation")?;
            }
            schema::TOPIC_ACTIONS => {
                frame.action = Action {
                    translation_m: ctx.vec3(&value, "translation")?,
                    rotation_vector_rad: ctx.vec3(&value, "rotation_vector")?,
                    gripper_close: ctx.num(&value, "gripper")? >= 0.5,
                };
            }
            schema::TOPIC_IMAGE => {
                let width = ctx.num(&value, "width")? as u32;
                let height = ctx.num(&value, "height")? as u32;
                let data = value
                    .get("data")
                    .and_then(Value::as_str)
                    .and_then(base64::decode)
                    .ok_or_else(|| ctx.err("`data` is not base64"))?;
                frame.image = Some(RgbImage {
                    width,
                    height,
                    data,
                });
            }
            _ => {}
        }
    }
    let episode = Episode {
        task: summary.task,
        labels: summary.labels,
        knowledge,
        bindings,
        rate_hz: summary.rate_hz,
        camera,
        frames: frames.into_values().collect(),
    };
    if episode.frames.len() as u64 != summary.frames {
        return Err(DatasetError::Malformed {
            path: path.to_path_buf(),
            reason: format!(
                "{} frames in the messages, {} in the metadata",
                episode.frames.len(),
                summary.frames
            ),
        });
    }
    Ok(episode)
}
