//! Bytes per frame of real composited frames: the camera images of a dataset's episodes (a `knowdemo
//! generate` run of a task whose camera has a background, recorded with `--image-format png` so that the
//! frames come back exactly as rendered), each measured raw, as PNG and as JPEG (the MCAP's default:
//! quality 90, 4:4:4). Prints one JSON line: frames, raw / PNG / JPEG bytes per frame, the largest JPEG
//! frame and whether it stays within the 25 KB (25,000 bytes) per frame target, and the JPEG frames' worst
//! PSNR.
//!
//! Run: `cargo run --release --example bench_composited_frames -- DATASET_DIR`

use std::path::PathBuf;

use knowdemo::dataset::mcap_file::{image_codec, read_episode_stored_images};
use knowdemo::dataset::ImageFormat;

/// The JPEG bytes a composited frame may take (per camera, 224x224, by default).
const TARGET_JPEG_BYTES: usize = 25_000;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Some(dir) = std::env::args().nth(1).map(PathBuf::from) else {
        eprintln!("usage: bench_composited_frames DATASET_DIR");
        std::process::exit(2);
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("episodes"))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    let (mut raw, mut png, mut jpeg, mut frames, mut largest) = (0u64, 0u64, 0u64, 0u64, 0usize);
    let (mut worst_psnr, mut side, mut stored) = (f64::INFINITY, (0, 0), Vec::new());
    for file in &files {
        let (_, images) = read_episode_stored_images(file)?;
        for image in images {
            let rgb = image_codec::decode(&image.data, &image.format)?;
            side = (rgb.width, rgb.height);
            raw += rgb.data.len() as u64;
            png += image_codec::encode(&rgb, ImageFormat::Png)?.len() as u64;
            let bytes = image_codec::encode(&rgb, ImageFormat::Jpeg)?;
            largest = largest.max(bytes.len());
            jpeg += bytes.len() as u64;
            worst_psnr = worst_psnr.min(image_codec::psnr(
                &rgb.data,
                &image_codec::decode(&bytes, "jpeg")?.data,
            ));
            frames += 1;
            if !stored.contains(&image.format) {
                stored.push(image.format);
            }
        }
    }
    if frames == 0 {
        eprintln!("{}: no camera images in its episodes", dir.display());
        std::process::exit(1);
    }
    let per = |bytes: u64| (bytes as f64 / frames as f64).round();
    println!(
        "{}",
        serde_json::json!({
            "episodes": files.len(),
            "frames": frames,
            "size": format!("{}x{}", side.0, side.1),
            "stored_as": stored,
            "raw_bytes_per_frame": per(raw),
            "png_bytes_per_frame": per(png),
            "jpeg_bytes_per_frame": per(jpeg),
            "jpeg_largest_frame_bytes": largest,
            "jpeg_within_25kb": largest <= TARGET_JPEG_BYTES,
            "jpeg_min_psnr_db": (worst_psnr * 10.0).round() / 10.0,
        })
    );
    Ok(())
}
