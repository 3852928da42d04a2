//! Writes a synthetic Drawer Storage episode (no simulation) as an MCAP file, for viewers and format checks.
//!
//! `cargo run --example write_sample_episode -- OUT.mcap [FRAMES] [WIDTH HEIGHT]` (defaults: 30 frames, 64x48).

use std::path::PathBuf;
use std::process::ExitCode;

use knowdemo::dataset::sample::{drawer_storage_episode, Closure};
use knowdemo::dataset::write_episode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first().map(PathBuf::from) else {
        eprintln!("usage: write_sample_episode OUT.mcap [FRAMES] [WIDTH HEIGHT]");
        return ExitCode::from(2);
    };
    let number =
        |i: usize, default: u32| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(default);
    let frames = number(1, 30) as usize;
    let episode =
        drawer_storage_episode(frames, Closure::HandleGrasp, number(2, 64), number(3, 48));
    match write_episode(&out, &episode) {
        Ok(summary) => {
            println!(
                "{} frames, {} bytes, mode {}",
                summary.frames, summary.size_bytes, summary.mode
            );
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(1)
        }
    }
}
