//! Writes synthetic Drawer Storage episodes (no simulation) as MCAP files, for viewers and format checks.
//!
//! - `cargo run --example write_sample_episode -- OUT.mcap [FRAMES] [WIDTH HEIGHT]`: one episode (handle-grasp
//!   closure; defaults: 30 frames, 64x48 images).
//! - `cargo run --example write_sample_episode -- --dataset DIR [FRAMES] [WIDTH HEIGHT]`: adds two episodes,
//!   one per closure mode (handle grasp, panel push), to the dataset directory DIR.

use std::path::PathBuf;
use std::process::ExitCode;

use knowdemo::dataset::sample::{drawer_storage_episode, Closure};
use knowdemo::dataset::{write_episode, DatasetError, DatasetWriter};

fn run(args: &[String]) -> Result<(), DatasetError> {
    let (dataset, rest) = match args.first().map(String::as_str) {
        Some("--dataset") => (true, args.get(1..).unwrap_or_default()),
        _ => (false, args),
    };
    let Some(out) = rest.first().map(PathBuf::from) else {
        eprintln!("usage: write_sample_episode (OUT.mcap | --dataset DIR) [FRAMES] [WIDTH HEIGHT]");
        std::process::exit(2);
    };
    let number =
        |i: usize, default: u32| rest.get(i).and_then(|a| a.parse().ok()).unwrap_or(default);
    let (frames, width, height) = (number(1, 30) as usize, number(2, 64), number(3, 48));
    if dataset {
        let mut writer = DatasetWriter::open(&out)?;
        for closure in [Closure::HandleGrasp, Closure::PanelPush] {
            let entry = writer.add(&drawer_storage_episode(frames, closure, width, height))?;
            println!(
                "{}: {} frames, mode {}",
                entry.file, entry.frames, entry.mode
            );
        }
    } else {
        let episode = drawer_storage_episode(frames, Closure::HandleGrasp, width, height);
        let summary = write_episode(&out, &episode)?;
        println!(
            "{} frames, {} bytes, mode {}",
            summary.frames, summary.size_bytes, summary.mode
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(1)
        }
    }
}
