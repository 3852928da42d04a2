//! A dataset directory: `DIR/episodes/episode_NNNNNN.mcap` plus `DIR/index.jsonl` (one [`EpisodeEntry`] per
//! line, sorted by file name).
//!
//! The index is a cache: [`list_episodes`] trusts an entry only if its file exists with the recorded size,
//! and rebuilds the others from the files' metadata, so a missing, stale or damaged index is never an error.
//! Writer temporaries (`.<name>.partial`) are skipped by readers and removed by [`DatasetWriter::open`].
//! One writer per directory at a time.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::mcap_file::{
    is_partial_name, write_episode_as, EpisodeSummary, EpisodeWriter, ImageFormat,
};
use super::{read_summary, DatasetError, Episode, EpisodeHeader, ExecutionLabels};

/// Sub-directory holding the episode files.
pub const EPISODES_DIR: &str = "episodes";
/// Folder of the rollouts of failed attempts (`generate --record-failed`): not episodes of the dataset
/// (not indexed, listed or exported), kept to look at (`knowdemo report` replays them).
pub const FAILED_DIR: &str = "failed";
/// File name of the index.
pub const INDEX_FILE: &str = "index.jsonl";

/// One episode of a dataset directory, as listed in the index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEntry {
    /// Path relative to the dataset directory (`episodes/episode_000000.mcap`).
    pub file: String,
    /// The task instruction.
    pub task: String,
    /// Execution mode id (`ExecutionMode::id`).
    pub mode: String,
    /// The verified labels.
    pub labels: ExecutionLabels,
    /// Number of frames.
    pub frames: u64,
    /// Duration, seconds.
    pub duration_s: f64,
    /// File size, bytes (used to detect a stale index entry).
    pub size_bytes: u64,
}

impl EpisodeEntry {
    fn from_summary(file: String, summary: EpisodeSummary) -> Self {
        Self {
            file,
            task: summary.task,
            mode: summary.mode,
            labels: summary.labels,
            frames: summary.frames,
            duration_s: summary.duration_s,
            size_bytes: summary.size_bytes,
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn read_index(dir: &Path) -> BTreeMap<String, EpisodeEntry> {
    let Ok(text) = std::fs::read_to_string(dir.join(INDEX_FILE)) else {
        return BTreeMap::new();
    };
    text.lines()
        .filter_map(|line| serde_json::from_str::<EpisodeEntry>(line).ok())
        .map(|entry| (entry.file.clone(), entry))
        .collect()
}

/// Episode file names (`*.mcap`, not hidden, not partial) in `DIR/episodes`, sorted.
fn episode_files(dir: &Path) -> Result<Vec<String>, DatasetError> {
    let episodes = dir.join(EPISODES_DIR);
    let read = std::fs::read_dir(&episodes).map_err(io_err(&episodes))?;
    let mut names = Vec::new();
    for item in read {
        let item = item.map_err(io_err(&episodes))?;
        let name = item.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || is_partial_name(&name) || !name.ends_with(".mcap") {
            continue;
        }
        if item.file_type().map_err(io_err(&episodes))?.is_file() {
            names.push(name);
        }
    }
    names.sort();
    Ok(names)
}

/// Lists the episodes of a dataset directory, sorted by file name, from the index where it is current and
/// from the files' metadata otherwise.
///
/// Errors: [`DatasetError::Io`] if `DIR/episodes` cannot be read; [`DatasetError::Unreadable`] listing every
/// episode file whose metadata cannot be read.
pub fn list_episodes(dir: &Path) -> Result<Vec<EpisodeEntry>, DatasetError> {
    let cached = read_index(dir);
    let mut entries = Vec::new();
    let mut errors = Vec::new();
    for name in episode_files(dir)? {
        let file = format!("{EPISODES_DIR}/{name}");
        let path = dir.join(&file);
        let size = std::fs::metadata(&path).map_err(io_err(&path))?.len();
        match cached.get(&file) {
            Some(entry) if entry.size_bytes == size => entries.push(entry.clone()),
            _ => match read_summary(&path) {
                Ok(summary) => entries.push(EpisodeEntry::from_summary(file, summary)),
                Err(err) => errors.push(err),
            },
        }
    }
    if errors.is_empty() {
        Ok(entries)
    } else {
        Err(DatasetError::Unreadable {
            dir: dir.to_path_buf(),
            errors,
        })
    }
}

/// The entries whose execution mode id is exactly `mode`, in order.
pub fn select_by_mode<'a>(entries: &'a [EpisodeEntry], mode: &str) -> Vec<&'a EpisodeEntry> {
    entries.iter().filter(|e| e.mode == mode).collect()
}

/// Episodes per execution mode id.
pub fn mode_counts(entries: &[EpisodeEntry]) -> BTreeMap<String, usize> {
    let mut counts = BTreeMap::new();
    for entry in entries {
        *counts.entry(entry.mode.clone()).or_insert(0) += 1;
    }
    counts
}

/// Writes `DIR/index.jsonl` atomically (partial file, fsync, rename).
///
/// Errors: [`DatasetError::Io`], [`DatasetError::Malformed`] if an entry cannot be serialised.
pub fn write_index(dir: &Path, entries: &[EpisodeEntry]) -> Result<(), DatasetError> {
    let final_path = dir.join(INDEX_FILE);
    let mut text = String::new();
    for entry in entries {
        let line = serde_json::to_string(entry).map_err(|e| DatasetError::Malformed {
            path: final_path.clone(),
            reason: format!("cannot serialise the entry of {}: {e}", entry.file),
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    if let Err(source) = crate::fsutil::write_atomic(&final_path, text.as_bytes()) {
        return Err(DatasetError::Io {
            path: final_path,
            source,
        });
    }
    Ok(())
}

/// Adds episodes to a dataset directory, keeping the index current.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    entries: Vec<EpisodeEntry>,
    next_index: u64,
    image_format: ImageFormat,
}

/// The file (relative to the dataset directory) of the rollout of failed attempt `attempt`.
pub fn failed_attempt_file(attempt: u64) -> String {
    format!("{FAILED_DIR}/attempt_{attempt:06}.mcap")
}

/// The episode file (relative to the dataset directory) of a generation run's attempt `attempt`.
pub fn attempt_file(attempt: u64) -> String {
    format!("{EPISODES_DIR}/episode_{attempt:06}.mcap")
}

/// The attempt (or sequence) number of an episode file name `episodes/episode_N.mcap`.
pub fn episode_number(file: &str) -> Option<u64> {
    file.strip_prefix(&format!("{EPISODES_DIR}/episode_"))?
        .strip_suffix(".mcap")?
        .parse()
        .ok()
}

impl DatasetWriter {
    /// Opens (creating if needed) a dataset directory, removes stray partial files from an interrupted
    /// writer and lists the episodes already there; new episodes are numbered after the highest one.
    ///
    /// Errors: [`DatasetError::Io`], and those of [`list_episodes`].
    pub fn open(dir: &Path) -> Result<Self, DatasetError> {
        let episodes = dir.join(EPISODES_DIR);
        std::fs::create_dir_all(&episodes).map_err(io_err(&episodes))?;
        for folder in [dir, episodes.as_path()] {
            let read = std::fs::read_dir(folder).map_err(io_err(folder))?;
            for item in read.flatten() {
                if is_partial_name(&item.file_name().to_string_lossy()) {
                    let path = item.path();
                    std::fs::remove_file(&path).map_err(io_err(&path))?;
                }
            }
        }
        let entries = list_episodes(dir)?;
        let next_index = entries
            .iter()
            .filter_map(|e| episode_number(&e.file))
            .max()
            .map_or(0, |n| n + 1);
        let writer = Self {
            dir: dir.to_path_buf(),
            entries,
            next_index,
            image_format: ImageFormat::default(),
        };
        write_index(&writer.dir, &writer.entries)?;
        Ok(writer)
    }

    /// Stores the images of the episodes added from now on in `format` (default [`ImageFormat::Jpeg`]).
    pub fn with_image_format(mut self, format: ImageFormat) -> Self {
        self.image_format = format;
        self
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The episodes in the directory, including those added through this writer.
    pub fn entries(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    fn next_file(&self) -> String {
        format!("{EPISODES_DIR}/episode_{:06}.mcap", self.next_index)
    }

    /// Writes a whole episode as the next `episodes/episode_NNNNNN.mcap` and updates the index.
    ///
    /// Errors: those of [`write_episode_as`] and [`write_index`]; on error no episode file is added.
    pub fn add(&mut self, episode: &Episode) -> Result<EpisodeEntry, DatasetError> {
        let file = self.next_file();
        let summary = write_episode_as(&self.dir.join(&file), episode, self.image_format)?;
        self.commit(file, summary)
    }

    /// Writes the episode of attempt `attempt` as `episodes/episode_<attempt, 6 digits>.mcap` and updates the
    /// index (a generation run's naming: a shard's episodes never collide with another's).
    ///
    /// Errors: [`DatasetError::Malformed`] when that file is already in the dataset; those of
    /// [`write_episode_as`] and [`write_index`]; on error no episode file is added.
    pub fn add_attempt(
        &mut self,
        attempt: u64,
        episode: &Episode,
    ) -> Result<EpisodeEntry, DatasetError> {
        let file = attempt_file(attempt);
        if self.entries.iter().any(|e| e.file == file) {
            return Err(DatasetError::Malformed {
                path: self.dir.join(&file),
                reason: format!("attempt {attempt} is already recorded in this dataset"),
            });
        }
        let summary = write_episode_as(&self.dir.join(&file), episode, self.image_format)?;
        let entry = EpisodeEntry::from_summary(file, summary);
        self.entries.push(entry.clone());
        self.entries.sort_by(|a, b| a.file.cmp(&b.file));
        self.next_index = self.next_index.max(attempt + 1);
        write_index(&self.dir, &self.entries)?;
        Ok(entry)
    }

    /// Writes the rollout of failed attempt `attempt` as [`failed_attempt_file`] (replacing an earlier one
    /// of the same attempt: a resumed run reruns it to the same bytes); the index is not touched. Returns
    /// the file, relative to the dataset directory.
    ///
    /// Errors: creating the folder, and those of [`write_episode_as`] (an invalid frame: nothing is left).
    pub fn add_failed_attempt(
        &mut self,
        attempt: u64,
        episode: &Episode,
    ) -> Result<String, DatasetError> {
        let file = failed_attempt_file(attempt);
        let folder = self.dir.join(FAILED_DIR);
        std::fs::create_dir_all(&folder).map_err(io_err(&folder))?;
        write_episode_as(&self.dir.join(&file), episode, self.image_format)?;
        Ok(file)
    }

    /// Starts streaming the next episode; hand the writer back to [`finish_episode`](Self::finish_episode).
    ///
    /// Errors: those of [`EpisodeWriter::create`].
    pub fn start_episode(&mut self, header: EpisodeHeader) -> Result<EpisodeWriter, DatasetError> {
        Ok(
            EpisodeWriter::create(&self.dir.join(self.next_file()), header)?
                .with_image_format(self.image_format),
        )
    }

    /// Finishes a streamed episode and adds it to the index.
    ///
    /// Errors: those of [`EpisodeWriter::finish`] and [`write_index`].
    pub fn finish_episode(&mut self, writer: EpisodeWriter) -> Result<EpisodeEntry, DatasetError> {
        let file = self.next_file();
        if writer.final_path() != self.dir.join(&file) {
            return Err(DatasetError::Malformed {
                path: writer.final_path().to_path_buf(),
                reason: format!("not the writer of the next episode `{file}`"),
            });
        }
        let summary = writer.finish()?;
        self.commit(file, summary)
    }

    fn commit(
        &mut self,
        file: String,
        summary: EpisodeSummary,
    ) -> Result<EpisodeEntry, DatasetError> {
        let entry = EpisodeEntry::from_summary(file, summary);
        self.entries.push(entry.clone());
        self.entries.sort_by(|a, b| a.file.cmp(&b.file));
        self.next_index += 1;
        write_index(&self.dir, &self.entries)?;
        Ok(entry)
    }
}
