//! `knowdemo schema`: prints the JSON Schema of the knowledge file (generated from the types), or of the pose
//! track file with `--track`.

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
    println!("{}", serde_json::to_string_pretty(&schema)?);
    Ok(ExitCode::SUCCESS)
}
