//! `knowdemo dataset`: list a dataset directory's episodes with their labels, select episodes by execution
//! mode, merge the shard directories of one generation run.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use crate::cli::InputError;
use crate::dataset::{index, list_episodes, select_by_mode, DatasetError, EpisodeEntry};

/// Arguments of `knowdemo dataset`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: DatasetCommand,
}

/// The `dataset` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum DatasetCommand {
    /// List the episodes of a dataset directory: file, execution mode, frames, duration, the cameras it
    /// has images of, labels.
    Ls {
        /// The dataset directory (holding `episodes/*.mcap` and `index.jsonl`).
        dir: PathBuf,
    },
    /// Print (or write to a file) the paths of the episodes with an execution mode.
    Select {
        /// The dataset directory.
        dir: PathBuf,
        /// The execution mode id, exactly as `dataset ls` prints it.
        #[arg(long)]
        mode: String,
        /// Write the paths here (one per line, atomically) instead of printing them.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Merge shard directories of one generation run (`generate --attempts`): the same task, settings
    /// and seed, disjoint attempt ranges, each finished; writes the merged dataset (the same episodes and
    /// index as one run over the union of the attempts) with a merged summary, and reports gaps.
    Merge {
        /// The shard directories.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// The merged dataset's directory (must be absent or empty).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Writes the merged summary (the fold of every merged attempt's record) into the merged directory.
fn merged_summary(
    dir: &Path,
    merged: &crate::dataset::merge::Merged,
    out: &Path,
) -> Result<crate::generate::GenerateSummary, crate::dataset::merge::MergeError> {
    use crate::dataset::merge::MergeError;
    let bad = |reason: String| {
        MergeError::Dataset(DatasetError::Malformed {
            path: dir.join(crate::dataset::journal::JOURNAL_FILE),
            reason,
        })
    };
    let mut summary = crate::generate::GenerateSummary {
        task: merged.identity.task.clone(),
        seed: merged.identity.seed,
        dataset: out.to_path_buf(),
        ..Default::default()
    };
    let mut walls: std::collections::BTreeMap<u64, f64> = Default::default();
    for line in &merged.lines {
        let record: crate::generate::AttemptRecord = serde_json::from_value(line.record.clone())
            .map_err(|e| bad(format!("attempt {}: {e}", line.attempt)))?;
        summary.add(&record);
        let w = walls.entry(line.session).or_default();
        *w = w.max(line.elapsed_s);
    }
    let wall: f64 = walls.values().sum();
    summary.time_s.insert("total".into(), wall);
    summary.finish(wall);
    summary.rate_hz = merged
        .identity
        .settings
        .get("--rate")
        .and_then(|r| r.parse().ok())
        .unwrap_or_default();
    summary.image_size = merged
        .identity
        .settings
        .get("--image-size")
        .and_then(|r| r.parse().ok());
    let text = serde_json::to_string_pretty(&summary)
        .map_err(|e| bad(format!("cannot serialise the summary: {e}")))?;
    let path = dir.join("summary.json");
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .map_err(|source| MergeError::Io { path, source })?;
    Ok(summary)
}

fn merge(shards: &[PathBuf], out: &Path) -> anyhow::Result<ExitCode> {
    let mut verified = 0;
    let merged = crate::dataset::merge::merge_shards(shards, out, |dir, merged| {
        verified = merged_summary(dir, merged, out)?.verified;
        Ok(())
    })
    .map_err(|e| anyhow::Error::new(InputError(e.to_string())))?;
    println!(
        "merged {} shard(s) into {}: attempts {}, {} verified of {} attempts",
        shards.len(),
        out.display(),
        super::run_state::show_ranges(&merged.attempts),
        verified,
        merged.lines.len()
    );
    if !merged.gaps.is_empty() {
        eprintln!(
            "gaps: attempts {} are in no shard",
            super::run_state::show_ranges(&merged.gaps)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Bad input (a missing directory, an unreadable episode) is reported as an input error (exit 2).
fn load(dir: &Path) -> anyhow::Result<Vec<EpisodeEntry>> {
    list_episodes(dir).map_err(|err| match err {
        DatasetError::Io { .. } | DatasetError::Unreadable { .. } => anyhow::Error::new(
            InputError(format!("cannot list dataset {}: {err}", dir.display())),
        ),
        other => anyhow::Error::new(other).context(format!("listing dataset {}", dir.display())),
    })
}

fn labels_summary(entry: &EpisodeEntry) -> String {
    entry
        .labels
        .subtasks
        .iter()
        .map(|s| {
            let strategy = s
                .grasp_strategy
                .as_deref()
                .map(|g| format!("/{g}"))
                .unwrap_or_default();
            format!(
                "{}({}: {} {}{})",
                s.subtask,
                s.target_entities.join("+"),
                s.contact_part,
                s.interaction_mode,
                strategy
            )
        })
        .collect::<Vec<_>>()
        .join(" ")
}

fn ls(dir: &Path) -> anyhow::Result<ExitCode> {
    let entries = load(dir)?;
    let mut out = std::io::stdout().lock();
    let mut rows: Vec<[String; 6]> = Vec::with_capacity(entries.len());
    for e in &entries {
        let path = dir.join(&e.file);
        let summary = crate::dataset::read_summary(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let cameras = crate::dataset::cameras::recorded(&summary);
        rows.push([
            e.file.clone(),
            e.mode.clone(),
            e.frames.to_string(),
            format!("{:.2}", e.duration_s),
            if cameras.is_empty() {
                "-".into()
            } else {
                cameras.join(",")
            },
            labels_summary(e),
        ]);
    }
    let header = [
        "episode",
        "mode",
        "frames",
        "duration_s",
        "images",
        "labels",
    ]
    .map(String::from);
    let mut widths = header.clone().map(|h| h.len());
    for row in &rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    for row in std::iter::once(&header).chain(&rows) {
        let [file, mode, frames, duration, images, labels] = row;
        let [wf, wm, wn, wd, wi, _] = widths;
        writeln!(
            out,
            "{file:<wf$}  {mode:<wm$}  {frames:>wn$}  {duration:>wd$}  {images:<wi$}  {labels}"
        )?;
    }
    let counts = index::mode_counts(&entries);
    writeln!(
        out,
        "{} episode(s), {} execution mode(s)",
        entries.len(),
        counts.len()
    )?;
    for (mode, count) in counts {
        writeln!(out, "  {count:>4}  {mode}")?;
    }
    Ok(ExitCode::SUCCESS)
}

fn select(dir: &Path, mode: &str, out: Option<&Path>) -> anyhow::Result<ExitCode> {
    let entries = load(dir)?;
    let selected = select_by_mode(&entries, mode);
    if selected.is_empty() {
        let present: Vec<String> = index::mode_counts(&entries).into_keys().collect();
        return Err(anyhow::Error::new(InputError(format!(
            "no episode of {} has mode `{mode}`; modes present: {}",
            dir.display(),
            if present.is_empty() {
                "none".to_owned()
            } else {
                present.join(", ")
            }
        ))));
    }
    let mut text = String::new();
    for entry in &selected {
        text.push_str(&dir.join(&entry.file).display().to_string());
        text.push('\n');
    }
    match out {
        None => std::io::stdout().lock().write_all(text.as_bytes())?,
        Some(path) => {
            crate::fsutil::write_atomic(path, text.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            eprintln!(
                "{} episode path(s) written to {}",
                selected.len(),
                path.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs a `dataset` subcommand.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        DatasetCommand::Ls { dir } => ls(&dir),
        DatasetCommand::Select { dir, mode, out } => select(&dir, &mode, out.as_deref()),
        DatasetCommand::Merge { shards, out } => merge(&shards, &out),
    }
}
