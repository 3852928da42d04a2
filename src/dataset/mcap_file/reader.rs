//! Reading episodes back: the metadata and summary only ([`read_summary`], the file's tail) or everything
//! ([`read_episode`]).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use serde_json::Value;

use super::foxglove::{self, MessageContext};
use super::{io_err, mcap_err, EpisodeSummary, FORMAT, FORMAT_WRIST};
use crate::dataset::episode::{
    Action, CameraCalibration, Episode, Frame, WristCamera, TCP_FRAME_ID,
};
use crate::dataset::{schema, DatasetError, ExecutionLabels};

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
    size: u64,
    summary: &mcap::Summary,
) -> Result<MetadataRecords, DatasetError> {
    let mut records = BTreeMap::new();
    for index in &summary.metadata_indexes {
        // A length read from the file is checked against the file before anything is allocated for it.
        let inside = index
            .offset
            .checked_add(index.length)
            .is_some_and(|end| end <= size);
        let length = usize::try_from(index.length)
            .ok()
            .filter(|_| inside)
            .ok_or_else(|| DatasetError::Malformed {
                path: path.to_path_buf(),
                reason: format!(
                    "the index of metadata `{}` claims {} bytes at offset {}, past the end of the \
                     {size}-byte file",
                    index.name, index.length, index.offset
                ),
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
    let records = read_metadata_records(path, &mut file, size, &summary)?;
    let format = meta(path, &records, "episode", "format")?;
    if format != FORMAT && format != FORMAT_WRIST {
        return Err(DatasetError::BadMetadata {
            path: path.to_path_buf(),
            name: "episode".into(),
            key: "format".into(),
            reason: format!("`{format}`, expected `{FORMAT}` or `{FORMAT_WRIST}`"),
        });
    }
    let labels: ExecutionLabels = meta_json(path, &records, "labels", "json")?;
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

/// Reads a whole episode back (frames included). Times come back rounded to the nanosecond.
///
/// Errors: as [`read_summary`], plus [`DatasetError::BadMessage`] naming the topic and sequence number.
pub fn read_episode(path: &Path) -> Result<Episode, DatasetError> {
    read_frames(path, true).map(|(episode, _)| episode)
}

/// One image of an episode as the file stores it: the compressed bytes, not decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredImage {
    /// The frame's index in [`Episode::frames`].
    pub frame: usize,
    /// `jpeg` or `png` (a `foxglove.RawImage` of an earlier episode comes back encoded as `png`).
    pub format: String,
    /// The encoded image.
    pub data: Vec<u8>,
}

/// Reads an episode like [`read_episode`] but leaves its images encoded: every frame's `image` and
/// `wrist_image` is `None` and the fixed camera's images come back as stored, in frame order (decoding
/// them all is most of a full read's time).
///
/// Errors: as [`read_episode`].
pub fn read_episode_stored_images(
    path: &Path,
) -> Result<(Episode, Vec<StoredImage>), DatasetError> {
    read_frames(path, false).map(|(episode, images)| (episode, images.front))
}

/// The encoded images of an episode per camera, each in frame order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StoredCameraImages {
    /// The fixed camera's (`/camera/image`).
    pub front: Vec<StoredImage>,
    /// The wrist camera's (`/wrist/image`; empty without a wrist camera).
    pub wrist: Vec<StoredImage>,
}

/// [`read_episode_stored_images`] with every camera's images.
///
/// Errors: as [`read_episode`].
pub fn read_episode_stored_camera_images(
    path: &Path,
) -> Result<(Episode, StoredCameraImages), DatasetError> {
    read_frames(path, false)
}

/// The messages of an episode file in file order, streamed from the file. Every record length is checked
/// against the file's size before anything is allocated for it (`mcap::MessageStream` checks none: a
/// length near `u64::MAX` overflows its arithmetic and panics).
struct Messages<'p> {
    path: &'p Path,
    file: File,
    reader: mcap::sans_io::MessageReader,
}

impl<'p> Messages<'p> {
    fn open(path: &'p Path, size: u64) -> Result<Messages<'p>, DatasetError> {
        let file = File::open(path).map_err(io_err(path))?;
        let limit = usize::try_from(size).unwrap_or(usize::MAX);
        let options = mcap::sans_io::LinearReaderOptions::default().with_record_length_limit(limit);
        Ok(Messages {
            path,
            file,
            reader: mcap::sans_io::MessageReader::new_with_options(options),
        })
    }

    fn next(&mut self) -> Result<Option<mcap::Message<'static>>, DatasetError> {
        use mcap::sans_io::MessageReadEvent;
        while let Some(event) = self.reader.next_event() {
            match event.map_err(mcap_err(self.path))? {
                MessageReadEvent::ReadRequest(n) => {
                    let read = self
                        .file
                        .read(self.reader.insert(n))
                        .map_err(io_err(self.path))?;
                    self.reader.notify_read(read);
                }
                MessageReadEvent::Message(m) => return Ok(Some(m)),
            }
        }
        Ok(None)
    }
}

fn read_frames(
    path: &Path,
    decode_images: bool,
) -> Result<(Episode, StoredCameraImages), DatasetError> {
    let (summary, records) = read_summary_and_metadata(path)?;
    let camera: CameraCalibration = meta_json(path, &records, "episode", "camera")?;
    // A wrist camera is in the files of the second format only, and always there.
    let wrist_camera: Option<WristCamera> =
        if meta(path, &records, "episode", "format")? == FORMAT_WRIST {
            Some(meta_json(path, &records, "episode", "wrist_camera")?)
        } else {
            None
        };
    let wrist_frame = wrist_camera.as_ref().map(|w| w.frame_id.as_str());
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
        scene_joint_positions: BTreeMap::new(),
        action: Action {
            translation_m: Vector3::zeros(),
            rotation_vector_rad: Vector3::zeros(),
            gripper_close: false,
        },
        image: None,
        wrist_image: None,
    };
    let mut stored = Vec::new();
    let mut stored_wrist = Vec::new();
    let mut stream = Messages::open(path, summary.size_bytes)?;
    while let Some(message) = stream.next()? {
        let topic = message.channel.topic.as_str();
        let cx = MessageContext {
            path,
            topic,
            sequence: message.sequence,
        };
        let value: Value =
            serde_json::from_slice(&message.data).map_err(|e| cx.err(format!("not JSON: {e}")))?;
        let t = message.log_time;
        let frame = frames.entry(t).or_insert_with(|| blank(t));
        match topic {
            schema::TOPIC_JOINT_STATES => foxglove::decode_joint_states(&cx, &value, frame)?,
            schema::TOPIC_SCENE_JOINT_STATES => {
                foxglove::decode_scene_joint_states(&cx, &value, frame)?
            }
            schema::TOPIC_TF => {
                let (child, pose) = foxglove::decode_transform(&cx, &value)?;
                if child == TCP_FRAME_ID || child == camera.frame_id || Some(child) == wrist_frame {
                    // The TCP comes from /tcp_pose; the cameras from the metadata.
                } else {
                    frame.world_from_objects.insert(child.to_owned(), pose);
                }
            }
            schema::TOPIC_TCP_POSE => {
                frame.world_from_tcp = foxglove::decode_tcp_pose(&cx, &value)?
            }
            schema::TOPIC_ACTIONS => frame.action = foxglove::decode_action(&cx, &value)?,
            schema::TOPIC_IMAGE if decode_images => {
                frame.image = Some(foxglove::decode_image(&cx, &value)?)
            }
            schema::TOPIC_IMAGE => {
                let (format, data) = foxglove::stored_image(&cx, &value)?;
                stored.push((t, format, data));
            }
            schema::TOPIC_WRIST_IMAGE if wrist_camera.is_some() && decode_images => {
                frame.wrist_image = Some(foxglove::decode_image(&cx, &value)?)
            }
            schema::TOPIC_WRIST_IMAGE if wrist_camera.is_some() => {
                let (format, data) = foxglove::stored_image(&cx, &value)?;
                stored_wrist.push((t, format, data));
            }
            _ => {}
        }
    }
    let times: Vec<u64> = frames.keys().copied().collect();
    let episode = Episode {
        task: summary.task,
        labels: summary.labels,
        knowledge,
        bindings,
        rate_hz: summary.rate_hz,
        camera,
        wrist_camera,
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
    let in_frames = |images: Vec<(u64, String, Vec<u8>)>| -> Vec<StoredImage> {
        images
            .into_iter()
            .filter_map(|(t, format, data)| {
                let frame = times.binary_search(&t).ok()?;
                Some(StoredImage {
                    frame,
                    format,
                    data,
                })
            })
            .collect()
    };
    let stored = StoredCameraImages {
        front: in_frames(stored),
        wrist: in_frames(stored_wrist),
    };
    Ok((episode, stored))
}
