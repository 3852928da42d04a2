//! Benchmark of episode recording: writing synthetic episodes (MCAP, JSON messages, JPEG images, zstd), reading a
//! summary, reading a whole episode back, and listing a dataset directory. Prints figures; asserts nothing.
//!
//! Run: `cargo run --release --example bench_dataset -- [episodes] [frames] [width] [height]`
//! (defaults: 5 episodes of 100 frames at 320x240).

use std::time::Instant;

use knowdemo::dataset::sample::{drawer_storage_episode, Closure};
use knowdemo::dataset::{list_episodes, read_episode, read_summary, DatasetWriter};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let arg = |i: usize, default: usize| args.get(i).copied().unwrap_or(default);
    let (episodes, frames) = (arg(0, 5), arg(1, 100));
    let (width, height) = (arg(2, 320) as u32, arg(3, 240) as u32);
    let tmp = std::env::temp_dir().join(format!("knowdemo-bench-dataset-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);

    let made: Vec<_> = (0..episodes)
        .map(|i| {
            let closure = if i % 2 == 0 {
                Closure::HandleGrasp
            } else {
                Closure::PanelPush
            };
            drawer_storage_episode(frames, closure, width, height)
        })
        .collect();
    let mut writer = DatasetWriter::open(&tmp)?;
    let start = Instant::now();
    let mut bytes = 0;
    for episode in &made {
        bytes += writer.add(episode)?.size_bytes;
    }
    let write_s = start.elapsed().as_secs_f64();
    let total_frames = (episodes * frames) as f64;
    let raw_image = f64::from(width * height * 3);
    println!(
        "write: {episodes} episodes x {frames} frames ({width}x{height} rgb8): {:.1} ms/episode, {:.2} ms/frame, \
         {:.0} kB/frame on disk (raw image {:.0} kB)",
        1e3 * write_s / episodes as f64,
        1e3 * write_s / total_frames,
        bytes as f64 / total_frames / 1e3,
        raw_image / 1e3
    );

    let first = tmp.join(&writer.entries()[0].file);
    let start = Instant::now();
    let reps = 20;
    for _ in 0..reps {
        read_summary(&first)?;
    }
    println!(
        "read_summary: {:.3} ms/file",
        1e3 * start.elapsed().as_secs_f64() / f64::from(reps)
    );

    let start = Instant::now();
    let back = read_episode(&first)?;
    println!(
        "read_episode: {:.1} ms for {} frames ({:.2} ms/frame)",
        1e3 * start.elapsed().as_secs_f64(),
        back.frames.len(),
        1e3 * start.elapsed().as_secs_f64() / back.frames.len() as f64
    );

    std::fs::remove_file(tmp.join("index.jsonl"))?;
    let start = Instant::now();
    let listed = list_episodes(&tmp)?;
    let rebuild_s = start.elapsed().as_secs_f64();
    writer = DatasetWriter::open(&tmp)?;
    let start = Instant::now();
    list_episodes(&tmp)?;
    println!(
        "list {} episodes: {:.2} ms without index (from file summaries), {:.2} ms with index ({} entries)",
        listed.len(),
        1e3 * rebuild_s,
        1e3 * start.elapsed().as_secs_f64(),
        writer.entries().len()
    );
    std::fs::remove_dir_all(&tmp)?;
    Ok(())
}
