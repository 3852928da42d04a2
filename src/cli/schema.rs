//! `knowdemo schema`: prints the JSON Schema of the knowledge file (generated from the types), or of the pose
//! track file with `--track`.

use std::io::Write;
use std::process::ExitCode;

/// Arguments of `knowdemo schema`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print the schema of a pose track file (`motion/*.json`) instead.
    #[arg(long)]
    pub track: bool,
}

/// Prints the schema as pretty JSON.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let schema = if args.track {
        schemars::schema_for!(crate::motion::PoseTrackFile).to_value()
    } else {
        crate::knowledge::schema()
    };
    let text = serde_json::to_string_pretty(&schema)?;
    let mut out = std::io::stdout().lock();
    // A closed pipe (`knowdemo schema | head`) is not a failure.
    match writeln!(out, "{text}") {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(ExitCode::SUCCESS),
    }
}
