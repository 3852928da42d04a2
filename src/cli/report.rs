//! `knowdemo report DIR [--out DIR/report]`: the HTML report of a generation dataset (see
//! [`crate::report`]), or of a `study grasp` / `study modes` folder (Table 2 / Table 1 beside the paper's,
//! and the reports of the study's runs). The 3-D replays need the task folder (its scene, and the attempts' initial states,
//! sampled again from the run's seed and settings): `--task`, else `models/tasks/<task>` when it holds the
//! run's task.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use crate::attempt::CandidateConfig;
use crate::dataset::journal::read_run;
use crate::dataset::Episode;
use crate::plan::run::RunItem;
use crate::report::{write_report, Replayer, ReportOptions, ReportSummary};

use super::InputError;

/// Arguments of `knowdemo report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A generation dataset directory (what `generate --out` wrote).
    pub dir: PathBuf,
    /// The report's directory. Default: DIR/report.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The run's task folder (for the 3-D replays). Default: models/tasks/<task> if it is the run's task.
    #[arg(long)]
    pub task: Option<PathBuf>,
    /// Episodes with a 3-D replay, at most (the first of each execution mode first).
    #[arg(long, default_value_t = 10)]
    pub replays: usize,
    /// Failed attempts with a 3-D replay of their rollout, at most (those `generate --record-failed`
    /// recorded, in attempt order).
    #[arg(long, default_value_t = 5)]
    pub failed_replays: usize,
    /// Images per episode in its strip, at most.
    #[arg(long, default_value_t = 12)]
    pub images: usize,
}

/// Replays in Drake's Meshcat, at the attempts' initial states.
struct DrakeReplayer {
    scene: PathBuf,
    /// The initial state (`Layout::to_json`) per attempt that reached the planner.
    layouts: BTreeMap<u64, serde_json::Value>,
}

impl Replayer for DrakeReplayer {
    fn replay(&mut self, attempt: u64, episode: &Episode) -> Result<(String, f64), String> {
        let layout = self.layouts.get(&attempt);
        crate::backend::replay::replay(&self.scene, layout, episode)
            .map(|r| (r.html, r.duration_s))
            .map_err(|e| e.to_string())
    }
}

/// The task folder of the run in `dir`: `task` when given, else `models/tasks/<task>` when its knowledge
/// is the run's task; `Err` with the reason otherwise.
fn task_folder(
    dir: &Path,
    task: Option<&Path>,
) -> Result<(PathBuf, crate::dataset::journal::RunFile), String> {
    let run = read_run(dir)
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("{} has no run.json", dir.display()))?;
    let folder = match task {
        Some(t) => t.to_path_buf(),
        None => Path::new("models/tasks").join(&run.identity.task),
    };
    let knowledge = crate::knowledge::Knowledge::load(
        &folder.join(crate::knowledge::KNOWLEDGE_FILE),
    )
    .map_err(|e| {
        format!(
            "the task folder {} does not load ({e}); pass --task",
            folder.display()
        )
    })?;
    if knowledge.task != run.identity.task {
        return Err(format!(
            "{} holds task {}, the run is of {}; pass --task",
            folder.display(),
            knowledge.task,
            run.identity.task
        ));
    }
    Ok((folder, run))
}

/// The replayer of the run in `dir`: its initial states sampled again from the run's seed and settings.
fn drake_replayer(dir: &Path, task: Option<&Path>) -> Result<(DrakeReplayer, String), String> {
    let (folder, run) = task_folder(dir, task)?;
    let first = run.attempts.iter().map(|r| r.0).min().unwrap_or(0);
    let end = run.attempts.iter().map(|r| r.1).max().unwrap_or(0);
    let flag = |k: &str| run.identity.settings.get(k).is_some_and(|v| v == "true");
    let config = CandidateConfig {
        first: first as usize,
        budget: end as usize,
        seed: run.identity.seed,
        guidance: !flag("--no-guidance"),
        reference_only: flag("--reference-only"),
    };
    let (knowledge, _, candidates) =
        super::candidates::load_task_run(&folder, &config).map_err(|e| format!("{e:#}"))?;
    let layouts = crate::attempt::run_items(&candidates)
        .into_iter()
        .filter_map(|item| match item {
            RunItem::Plan(request) => Some((request.candidate as u64, request.layout)),
            RunItem::Rejected(_) => None,
        })
        .collect();
    let replayer = DrakeReplayer {
        scene: folder.join("scene.json"),
        layouts,
    };
    Ok((replayer, knowledge.instruction))
}

/// Writes the report of `dir` into `options.out`, with replays when the task folder is found.
pub(crate) fn write(
    dir: &Path,
    task: Option<&Path>,
    mut options: ReportOptions,
) -> anyhow::Result<ReportSummary> {
    let mut replayer = None;
    if options.replays > 0 || options.failed_replays > 0 {
        match drake_replayer(dir, task) {
            Ok((r, instruction)) => {
                options.instruction.get_or_insert(instruction);
                replayer = Some(r);
            }
            Err(reason) => eprintln!("report: no 3-D replays: {reason}"),
        }
    }
    let summary = write_report(
        dir,
        &options,
        replayer.as_mut().map(|r| r as &mut dyn Replayer),
    )
    .map_err(|e| match e {
        crate::report::ReportError::NotADataset { .. }
        | crate::report::ReportError::Malformed { .. } => {
            anyhow::Error::new(InputError(e.to_string()))
        }
        e => anyhow::Error::new(e),
    })
    .with_context(|| format!("writing the report of {}", dir.display()))?;
    for w in &summary.warnings {
        eprintln!("report: {w}");
    }
    Ok(summary)
}

/// A study folder's report: each of its generation runs' reports (in the run's folder), then the
/// study page.
fn study(args: &Args) -> anyhow::Result<ExitCode> {
    for run in crate::report::study::study_runs(&args.dir) {
        let options = ReportOptions {
            images: args.images,
            replays: args.replays,
            failed_replays: args.failed_replays,
            ..ReportOptions::for_dir(&run)
        };
        let summary = write(&run, None, options)?;
        println!("report: {}", summary.index.display());
    }
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("report"));
    let index = crate::report::write_study_report(&args.dir, &out)
        .map_err(|e| anyhow::Error::new(InputError(e.to_string())))
        .with_context(|| format!("writing the study report of {}", args.dir.display()))?;
    println!("report: {}", index.display());
    Ok(ExitCode::SUCCESS)
}

/// Writes the report and prints its path.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let is_run = args.dir.join(crate::report::load::SUMMARY_FILE).is_file()
        || args.dir.join(crate::dataset::journal::RUN_FILE).is_file();
    if !is_run && crate::report::study::is_study(&args.dir) {
        return study(&args);
    }
    let options = ReportOptions {
        out: args.out.clone().unwrap_or_else(|| args.dir.join("report")),
        images: args.images,
        replays: args.replays,
        failed_replays: args.failed_replays,
        ..ReportOptions::for_dir(&args.dir)
    };
    let summary = write(&args.dir, args.task.as_deref(), options)?;
    println!(
        "report: {} ({} episode page(s), {} replay(s))",
        summary.index.display(),
        summary.episodes,
        summary.replays
    );
    Ok(ExitCode::SUCCESS)
}
