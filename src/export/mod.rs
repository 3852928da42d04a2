//! `knowdemo export`: a dataset directory's MCAP episodes (the source of truth) converted to the formats
//! trainers read, LeRobotDataset v3.0 / v2.1 ([`lerobot`]) and robomimic HDF5 with MimicGen's
//! `datagen_info` ([`robomimic`]). Episodes are read one at a time, turned into per-frame arrays
//! ([`arrays`]) and streamed to the writers of `knowdemo_bridge.export` through the backend; the output is
//! staged beside `--out` and renamed into place at the end.

pub mod arrays;
pub mod lerobot;
pub mod robomimic;

use std::path::{Path, PathBuf};

use crate::backend::export::{ArrayData, ExportWriter, NamedArray};
use crate::backend::{Backend, BackendError};
use crate::dataset::{list_episodes, read_episode, DatasetError, Episode, EpisodeEntry};

/// Feature name of the task's fixed external camera (`observation.images.front`, robomimic's
/// `front_image`), whatever its frame id in the MCAP.
pub const FIXED_CAMERA: &str = crate::dataset::cameras::FRONT;
/// Feature name of the camera on the Panda's hand (`observation.images.wrist`, robomimic's
/// `wrist_image`).
pub const WRIST_CAMERA: &str = crate::dataset::cameras::WRIST;

pub(crate) use crate::dataset::cameras::recorded as cameras_of;

/// Errors of an export. [`ExportError::is_input`] tells bad input (exit 2) from faults.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// An episode file (or the dataset directory) cannot be read; the error names the file.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The dataset directory has no episodes.
    #[error("{}: the dataset has no episodes", dir.display())]
    Empty {
        /// The dataset directory.
        dir: PathBuf,
    },
    /// The destination exists and is not empty.
    #[error("{}: the destination exists and is not empty", path.display())]
    NotEmpty {
        /// The `--out` path.
        path: PathBuf,
    },
    /// An episode cannot be exported as it is (its subtask boundaries, its rate, its images).
    #[error("{}: {reason}", path.display())]
    Episode {
        /// The episode file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The writer failed (`InputError` / `DestinationNotEmpty` from Python are bad input).
    #[error("export writer: {0}")]
    Backend(#[from] BackendError),
}

impl ExportError {
    /// Whether the error is about the input (the dataset, `--out`), not a fault while running.
    pub fn is_input(&self) -> bool {
        match self {
            ExportError::Backend(e) => matches!(
                e.source.python_type(),
                Some("InputError" | "DestinationNotEmpty")
            ),
            _ => true,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportSummary {
    /// The destination.
    pub out: PathBuf,
    /// `lerobot` or `robomimic`.
    pub target: String,
    /// `v3.0` / `v2.1` for LeRobot, `hdf5` for robomimic.
    pub format: String,
    /// Episodes exported.
    pub episodes: usize,
    /// Frames exported.
    pub frames: usize,
    /// Frames per second.
    pub fps: u32,
}

/// An owned array of an episode, before it is lent to the writer as a [`NamedArray`].
pub(crate) struct Column {
    path: String,
    shape: Vec<usize>,
    data: Buffer,
}

pub(crate) enum Buffer {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
    I64(Vec<i64>),
    Bool(Vec<bool>),
}

impl Column {
    pub(crate) fn new(path: impl Into<String>, shape: Vec<usize>, data: Buffer) -> Self {
        Self {
            path: path.into(),
            shape,
            data,
        }
    }

    fn named(&self) -> NamedArray<'_> {
        NamedArray {
            path: self.path.clone(),
            shape: self.shape.clone(),
            data: match &self.data {
                Buffer::F32(d) => ArrayData::F32(d),
                Buffer::F64(d) => ArrayData::F64(d),
                Buffer::U8(d) => ArrayData::U8(d),
                Buffer::I64(d) => ArrayData::I64(d),
                Buffer::Bool(d) => ArrayData::Bool(d),
            },
        }
    }
}

/// Refuses an `--out` that exists and is not empty (a folder with entries, a file with bytes).
pub fn check_destination(out: &Path) -> Result<(), ExportError> {
    let not_empty = match std::fs::metadata(out) {
        Err(_) => false,
        Ok(m) if m.is_dir() => std::fs::read_dir(out).map_or(true, |mut d| d.next().is_some()),
        Ok(m) => m.len() > 0,
    };
    if not_empty {
        return Err(ExportError::NotEmpty {
            path: out.to_path_buf(),
        });
    }
    Ok(())
}

/// The episodes of `dir` (listed, not read), refusing an empty dataset.
pub(crate) fn entries(dir: &Path) -> Result<Vec<EpisodeEntry>, ExportError> {
    let entries = list_episodes(dir)?;
    if entries.is_empty() {
        return Err(ExportError::Empty {
            dir: dir.to_path_buf(),
        });
    }
    Ok(entries)
}

/// The dataset rate as whole frames per second (the writers store no other timestamps).
pub(crate) fn fps(path: &Path, rate: f64) -> Result<u32, ExportError> {
    let fps = rate.round();
    if (rate - fps).abs() > 1e-9 || !(1.0..=1000.0).contains(&fps) {
        return Err(ExportError::Episode {
            path: path.to_path_buf(),
            reason: format!("rate {rate} Hz is not a whole number of frames per second"),
        });
    }
    Ok(fps as u32)
}

/// A `[T, H, W, 3]` image buffer with its shape.
pub(crate) type Frames = (Vec<usize>, Vec<u8>);

/// The frames of `camera` ([`FIXED_CAMERA`] or [`WRIST_CAMERA`]) as one `[T, H, W, 3]` buffer (taken
/// out of the episode), `None` when the episode has no images of it; an error when only some frames have
/// one or a size is off.
pub(crate) fn take_images(
    path: &Path,
    episode: &mut Episode,
    camera: &str,
) -> Result<Option<Frames>, ExportError> {
    let wrist = camera == WRIST_CAMERA;
    let image_of = |frame: &mut crate::dataset::Frame| {
        if wrist {
            frame.wrist_image.take()
        } else {
            frame.image.take()
        }
    };
    let with = episode
        .frames
        .iter()
        .filter(|f| {
            if wrist {
                f.wrist_image.is_some()
            } else {
                f.image.is_some()
            }
        })
        .count();
    if with == 0 {
        return Ok(None);
    }
    let bad = |reason: String| ExportError::Episode {
        path: path.to_path_buf(),
        reason,
    };
    let frames = episode.frames.len();
    if with != frames {
        return Err(bad(format!(
            "{with} of {frames} frames have an image of the {camera} camera"
        )));
    }
    let k = match (&episode.wrist_camera, wrist) {
        (Some(w), true) => w.intrinsics,
        (None, true) => return Err(bad("wrist images without a wrist camera".into())),
        (_, false) => episode.camera.intrinsics,
    };
    let (w, h) = (k.width as usize, k.height as usize);
    let mut data = Vec::with_capacity(frames * w * h * 3);
    for (i, frame) in episode.frames.iter_mut().enumerate() {
        let Some(image) = image_of(frame) else {
            continue;
        };
        if image.data.len() != w * h * 3 {
            return Err(bad(format!(
                "frame {i}: the {camera} camera's image is not {w}x{h} rgb8"
            )));
        }
        data.extend_from_slice(&image.data);
    }
    Ok(Some((vec![frames, h, w, 3], data)))
}

/// Reads every episode of `entries` in order, checks that its rate is `fps`, and hands its columns to
/// `writer`; aborts the writer on any error. `columns` builds one episode's scalars and arrays (its
/// index, path and the read episode).
pub(crate) fn stream(
    dir: &Path,
    entries: &[EpisodeEntry],
    fps: u32,
    writer: ExportWriter,
    mut columns: impl FnMut(
        usize,
        &Path,
        Episode,
    ) -> Result<(serde_json::Value, Vec<Column>), ExportError>,
) -> Result<(PathBuf, usize), ExportError> {
    let mut frames = 0;
    let mut run = || -> Result<(), ExportError> {
        for (i, entry) in entries.iter().enumerate() {
            let path = dir.join(&entry.file);
            let episode = read_episode(&path)?;
            let rate = self::fps(&path, episode.rate_hz)?;
            if rate != fps {
                return Err(ExportError::Episode {
                    path,
                    reason: format!("rate {rate} Hz, the first episode's is {fps} Hz"),
                });
            }
            frames += episode.frames.len();
            let (scalars, cols) = columns(i, &path, episode)?;
            let named: Vec<NamedArray<'_>> = cols.iter().map(Column::named).collect();
            writer.add_episode(&scalars, &named)?;
        }
        Ok(())
    };
    match run() {
        Ok(()) => Ok((writer.finish()?, frames)),
        Err(err) => {
            // A writer error has aborted the export already; a second abort is harmless.
            let _ = writer.abort();
            Err(err)
        }
    }
}

/// Opens a writer after the destination check (the writer checks again, atomically, at the end).
pub(crate) fn open(
    backend: &Backend,
    target: &str,
    out: &Path,
    dataset: &serde_json::Value,
    version: &str,
) -> Result<ExportWriter, ExportError> {
    check_destination(out)?;
    Ok(backend.open_export(target, out, dataset, version)?)
}
