//! `knowdemo evidence TASK_DIR [--json]`: the motion evidence of a task's pose tracks (`TASK_DIR/motion/*.json`,
//! or the folder itself when it has no `motion/`): relative motion spans per track pair and contact
//! candidates, as a table or as the JSON `knowdemo extract` shows the model.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use crate::cli::InputError;
use crate::motion::evidence::{evidence, load_tracks, Evidence, EvidenceOptions};

/// Arguments of `knowdemo evidence`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A task folder (tracks in its motion/) or a folder of track files.
    pub task: PathBuf,
    /// Print the evidence as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The evidence of the tracks under `dir` with the default tunables; bad tracks are an input error listing
/// every problem.
pub(crate) fn task_evidence(
    dir: &Path,
) -> anyhow::Result<(Vec<(PathBuf, crate::motion::PoseTrack)>, Evidence)> {
    let tracks = load_tracks(dir).map_err(|errors| {
        let mut msg = format!(
            "{}: the tracks are not valid ({} error(s)):",
            dir.display(),
            errors.len()
        );
        for e in &errors {
            let _ = write!(msg, "\n  {e}");
        }
        anyhow::Error::new(InputError(msg))
    })?;
    let plain: Vec<_> = tracks.iter().map(|(_, t)| t.clone()).collect();
    let e = evidence(&plain, &EvidenceOptions::default())
        .map_err(|e| anyhow::Error::new(InputError(e.to_string())))?;
    Ok((tracks, e))
}

/// Prints the evidence.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (_, e) = task_evidence(&args.task)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print!("{e}");
    }
    Ok(ExitCode::SUCCESS)
}
