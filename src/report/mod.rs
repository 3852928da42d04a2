//! The HTML report of a generation dataset (`knowdemo report DIR`): a static site that opens from
//! `file://` with no network (inline CSS, charts as inline SVG drawn with `plotters`, images and 3-D
//! replays written beside the pages).
//!
//! - [`load`]: what is read (`run.json`, `summary.json` or the journal's fold, the episode list).
//! - [`index_page`]: the run, the funnel, failures, modes, time per stage, plan quality, episode and
//!   failed-attempt lists.
//! - [`episode_page`]: per episode its labels, image strip, joint and gripper signals and replay.
//! - [`replay`]: the replay page around Meshcat's static export, and which episodes get one.
//! - [`study`]: a `study grasp` / `study modes` folder: Table 2 and Table 1 beside the paper's.
//! - [`charts`], [`html`]: the drawing and the markup.
//!
//! Layout of `OUT` (default `DIR/report`): `index.html`; `episodes/episode_N.html` per episode, with
//! `episodes/episode_N/` holding its sampled images and, for the replayed episodes, `replay.html`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::dataset::{
    failed_attempt_file, read_episode_stored_camera_images, read_episode_stored_images,
    DatasetError, Episode,
};

pub mod charts;
pub mod episode_page;
pub mod html;
pub mod index_page;
pub mod load;
pub mod replay;
pub mod study;

pub use load::{load_run, RunData, RunStatus};

/// Errors of the report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The directory holds no generation run.
    #[error("{}: not a generation dataset (no run.json, summary.json or journal.jsonl)", dir.display())]
    NotADataset { dir: PathBuf },
    /// A file of the dataset does not parse.
    #[error("{}: {reason}", path.display())]
    Malformed { path: PathBuf, reason: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("drawing a chart: {0}")]
    Chart(#[from] charts::ChartError),
}

/// Makes the Meshcat page of one episode's replay.
pub trait Replayer {
    /// Meshcat's static page of the replay of `episode`, recorded by attempt `attempt`, and its
    /// animation's length in seconds; `Err` with a reason the page shows when it cannot be made.
    fn replay(&mut self, attempt: u64, episode: &Episode) -> Result<(String, f64), String>;
}

/// What to write.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// The output directory.
    pub out: PathBuf,
    /// The task instruction, when known (else the first episode's).
    pub instruction: Option<String>,
    /// Images per episode in its strip, at most.
    pub images: usize,
    /// Episodes with a 3-D replay, at most ([`replay::choose_replays`]).
    pub replays: usize,
    /// Failed attempts with a 3-D replay of their recorded rollout (`failed/attempt_N.mcap`), at most: the
    /// first ones in attempt order.
    pub failed_replays: usize,
}

impl ReportOptions {
    /// The defaults for a dataset directory: `DIR/report`, 12 images, 10 replays of episodes and 5 of
    /// failed attempts.
    pub fn for_dir(dir: &Path) -> ReportOptions {
        ReportOptions {
            out: dir.join("report"),
            instruction: None,
            images: 12,
            replays: 10,
            failed_replays: 5,
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportSummary {
    pub index: PathBuf,
    pub episodes: usize,
    pub replays: usize,
    /// Replays that could not be made, with the reason (each also shown on its episode's page).
    pub warnings: Vec<String>,
}

fn write(path: &Path, data: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io)?;
    }
    std::fs::write(path, data).map_err(io)
}

/// Writes the report of a study folder ([`study::study_page`]) into `out/index.html`.
///
/// Errors: those of [`study::study_page`]; [`ReportError::Io`] writing.
pub fn write_study_report(dir: &Path, out: &Path) -> Result<PathBuf, ReportError> {
    let index = out.join("index.html");
    write(&index, study::study_page(dir, out)?.as_bytes())?;
    Ok(index)
}

/// Writes the report of the dataset in `dir`; `replayer` makes the replays (`None`: none, and the pages
/// say so).
///
/// Errors: [`load_run`]'s; an episode that does not read; [`ReportError::Io`] writing; a chart that
/// does not draw.
pub fn write_report(
    dir: &Path,
    options: &ReportOptions,
    mut replayer: Option<&mut dyn Replayer>,
) -> Result<ReportSummary, ReportError> {
    let data = load_run(dir)?;
    let chosen = replay::choose_replays(&data.episodes, options.replays);
    let mut links = Vec::new();
    let mut warnings = Vec::new();
    let mut replays = 0;
    for entry in &data.episodes {
        let stem = Path::new(&entry.file)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| entry.file.replace('/', "_"));
        let (episode, images) = read_episode_stored_camera_images(&dir.join(&entry.file))?;
        let outcome = data.outcome_of(&entry.file);
        let mut replay_link = None;
        let mut no_replay = None;
        match (chosen.contains(&entry.file), replayer.as_deref_mut()) {
            (false, _) => {
                no_replay = Some(format!(
                    "No replay: the report replays {} episode(s) (the first of each execution mode \
                     first; `knowdemo report --replays N`).",
                    options.replays
                ))
            }
            (true, None) => no_replay = Some("No replay: replays were turned off.".to_string()),
            (true, Some(r)) => {
                let attempt = crate::dataset::index::episode_number(&entry.file).unwrap_or(0);
                match r.replay(attempt, &episode) {
                    Ok((html, duration_s)) => {
                        let rel = format!("{stem}/replay.html");
                        let page = replay::replay_page(&html, duration_s);
                        write(&options.out.join("episodes").join(&rel), page.as_bytes())?;
                        replay_link = Some(rel);
                        replays += 1;
                    }
                    Err(reason) => {
                        warnings.push(format!("{}: no replay: {reason}", entry.file));
                        no_replay = Some(format!("The replay could not be made: {reason}"));
                    }
                }
            }
        }
        let (page, assets) = episode_page::episode_page(
            episode_page::EpisodeContext {
                entry,
                outcome,
                replay: replay_link.as_deref(),
                no_replay: no_replay.as_deref(),
                images: options.images,
            },
            &episode,
            &images,
        )?;
        let episodes_dir = options.out.join("episodes");
        for asset in assets {
            write(&episodes_dir.join(&asset.path), &asset.data)?;
        }
        let page_rel = format!("{stem}.html");
        write(&episodes_dir.join(&page_rel), page.as_bytes())?;
        links.push(index_page::EpisodeLink {
            file: entry.file.clone(),
            page: format!("episodes/{page_rel}"),
            replay: replay_link.map(|r| format!("episodes/{r}")),
        });
    }
    let mut failed_links = BTreeMap::new();
    let recorded_failures = data
        .summary
        .outcomes
        .iter()
        .filter(|o| o.failure.is_some())
        .map(|o| o.attempt as u64)
        .filter(|&a| dir.join(failed_attempt_file(a)).is_file())
        .take(options.failed_replays);
    for attempt in recorded_failures {
        let Some(r) = replayer.as_deref_mut() else {
            break;
        };
        let file = failed_attempt_file(attempt);
        let made = read_episode_stored_images(&dir.join(&file))
            .map_err(|e| e.to_string())
            .and_then(|(episode, _)| r.replay(attempt, &episode));
        match made {
            Ok((html, duration_s)) => {
                let rel = format!("failed/attempt_{attempt:06}/replay.html");
                let page = replay::replay_page(&html, duration_s);
                write(&options.out.join(&rel), page.as_bytes())?;
                failed_links.insert(
                    attempt,
                    index_page::FailedReplay {
                        page: rel,
                        duration_s,
                    },
                );
                replays += 1;
            }
            Err(reason) => warnings.push(format!("{file}: no replay: {reason}")),
        }
    }
    let index =
        index_page::index_page(&data, options.instruction.as_deref(), &links, &failed_links)?;
    let index_path = options.out.join("index.html");
    write(&index_path, index.as_bytes())?;
    Ok(ReportSummary {
        index: index_path,
        episodes: data.episodes.len(),
        replays,
        warnings,
    })
}

#[cfg(test)]
mod tests;
