//! `knowdemo candidates TASK_DIR --budget N --seed S [--no-guidance] [--reference-only] [--json FILE]`:
//! resolves a task folder's knowledge against its scene and runs Algorithm 1 up to planning; prints the
//! bindings, alternatives, admissible orders and every attempt's candidate (grasp poses, placements,
//! waypoint counts) or rejection; `--json` writes the whole run (plan requests included) atomically.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::attempt::report::{attempts_text, resolution_text};
use crate::attempt::{generate_candidates, CandidateConfig};
use crate::cli::InputError;
use crate::knowledge::{Knowledge, KNOWLEDGE_FILE};
use crate::scene::SceneIndex;

/// Arguments of `knowdemo candidates`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder holding knowledge.json and scene.json.
    pub task: PathBuf,
    /// The attempt budget B.
    #[arg(long, default_value_t = 20)]
    pub budget: usize,
    /// The run seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Turn task guidance off: strategy and approach rule drawn uniformly per candidate (the ablation).
    #[arg(long)]
    pub no_guidance: bool,
    /// Keep only the demonstrated contacts and the observed order.
    #[arg(long)]
    pub reference_only: bool,
    /// Write the full run as JSON to this file (atomically: a temporary file renamed into place).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Loads a task folder's knowledge and scene and runs the candidate loop; bad input is an [`InputError`].
pub(crate) fn load_run(
    task: &std::path::Path,
    config: &CandidateConfig,
) -> anyhow::Result<crate::attempt::CandidateRun> {
    load_task_run(task, config).map(|(_, _, run)| run)
}

/// Loads a task folder's knowledge and scene (bad files are input errors naming the file and field) and
/// runs the candidates.
pub(crate) fn load_task_run(
    task: &std::path::Path,
    config: &CandidateConfig,
) -> anyhow::Result<(Knowledge, SceneIndex, crate::attempt::CandidateRun)> {
    let kfile = task.join(KNOWLEDGE_FILE);
    let knowledge =
        Knowledge::load(&kfile).map_err(|e| anyhow::Error::new(InputError(e.to_string())))?;
    let sfile = task.join("scene.json");
    let index = SceneIndex::load(&sfile).map_err(|e| match e {
        crate::scene::SceneError::Io { .. }
        | crate::scene::SceneError::Syntax { .. }
        | crate::scene::SceneError::Invalid { .. } => anyhow::Error::new(InputError(e.to_string())),
    })?;
    let run = generate_candidates(&knowledge, &index, config).map_err(|e| {
        anyhow::Error::new(InputError(format!(
            "{}: cannot resolve the task against {}:\n{e}",
            kfile.display(),
            sfile.display()
        )))
    })?;
    Ok((knowledge, index, run))
}

/// Loads the task, runs the candidates, prints them.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let config = CandidateConfig {
        budget: args.budget,
        seed: args.seed,
        guidance: !args.no_guidance,
        reference_only: args.reference_only,
    };
    let run = load_run(&args.task, &config)?;
    print!("{}", resolution_text(&run));
    print!("{}", attempts_text(&run));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&run).context("serialising the run")?;
        crate::fsutil::write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
