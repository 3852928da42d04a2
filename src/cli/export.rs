//! `knowdemo export`: convert a dataset directory to a LeRobot dataset (v3.0 or v2.1) or a robomimic HDF5
//! file; prints one JSON line with what was written.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::cli::InputError;
use crate::export::arrays::ActionKind;
use crate::export::lerobot::LeRobotFormat;
use crate::export::{ExportError, ExportSummary};

/// Arguments of `knowdemo export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: ExportCommand,
}

/// The export targets.
#[derive(Debug, clap::Subcommand)]
pub enum ExportCommand {
    /// A LeRobotDataset folder: `observation.state`, `action`, `observation.images.front`, the task,
    /// and the labels `subtask_index`, `mode_index`, `verified`.
    Lerobot {
        /// The dataset directory (holding `episodes/*.mcap` and `index.jsonl`).
        dir: PathBuf,
        /// The LeRobot folder to write (must be absent or empty).
        #[arg(long)]
        out: PathBuf,
        /// The format version: v3.0 (lerobot >= 0.4) or v2.1 (lerobot 0.3, openpi).
        #[arg(long, value_enum, default_value = "v3.0")]
        format: LeRobotFormat,
        /// The dataset's repo id, which `LeRobotDataset(repo_id, root=OUT)` is given (printed; default
        /// `knowdemo/<dataset folder name>`).
        #[arg(long)]
        repo_id: Option<String>,
        /// What `action` holds: the next joint targets + gripper, or the TCP pose increment + gripper.
        #[arg(long, value_enum, default_value = "joint-position")]
        action: ActionKind,
    },
    /// A robomimic HDF5 file with MimicGen's `datagen_info`.
    Robomimic {
        /// The dataset directory.
        dir: PathBuf,
        /// The HDF5 file to write (must be absent or empty).
        #[arg(long)]
        out: PathBuf,
    },
}

fn input_or_fault(err: ExportError) -> anyhow::Error {
    if err.is_input() {
        // The writer's own message, without the Python traceback.
        let message = match &err {
            ExportError::Backend(e) => e.python_message().unwrap_or_else(|| e.to_string()),
            _ => err.to_string(),
        };
        InputError(message).into()
    } else {
        anyhow::Error::new(err).context("export")
    }
}

/// Runs `knowdemo export`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let backend = crate::backend::Backend::start()?;
    let start = std::time::Instant::now();
    let (summary, repo_id): (ExportSummary, Option<String>) = match args.command {
        ExportCommand::Lerobot {
            dir,
            out,
            format,
            repo_id,
            action,
        } => {
            let repo_id = repo_id.unwrap_or_else(|| {
                let name = dir.file_name().map(|n| n.to_string_lossy().into_owned());
                format!("knowdemo/{}", name.unwrap_or_else(|| "dataset".into()))
            });
            if repo_id.split('/').count() != 2 || repo_id.split('/').any(str::is_empty) {
                return Err(
                    InputError(format!("--repo-id must be OWNER/NAME, got `{repo_id}`")).into(),
                );
            }
            let summary = crate::export::lerobot::export(&backend, &dir, &out, format, action)
                .map_err(input_or_fault)?;
            (summary, Some(repo_id))
        }
        ExportCommand::Robomimic { dir, out } => {
            let summary =
                crate::export::robomimic::export(&backend, &dir, &out).map_err(input_or_fault)?;
            (summary, None)
        }
    };
    let mut line = serde_json::to_value(&summary)?;
    if let (Some(repo_id), Some(map)) = (repo_id, line.as_object_mut()) {
        map.insert("repo_id".into(), repo_id.into());
    }
    if let Some(map) = line.as_object_mut() {
        let seconds = (start.elapsed().as_secs_f64() * 1e3).round() / 1e3;
        map.insert("seconds".into(), seconds.into());
    }
    println!("{line}");
    Ok(ExitCode::SUCCESS)
}
