//! Writes the export benchmark's dataset: N synthetic Drawer Storage episodes (no simulation) of T frames
//! at 10 Hz with photo-like W x W RGB images (a textured background with sensor noise, a moving red disc),
//! the gripper closing once per grasping subtask so the export places every subtask boundary. Prints one
//! JSON line: frames, MCAP bytes per frame, raw / PNG / JPEG bytes per image of those frames, and the
//! JPEG images' worst PSNR.
//!
//! Run: `cargo run --release --example bench_export_dataset -- DIR [episodes] [frames] [width] [png]`
//! (defaults: 100 episodes of 80 frames, 224 pixels; a fifth argument `png` stores PNG images).

use std::path::PathBuf;

use knowdemo::dataset::mcap_file::image_codec;
use knowdemo::dataset::sample::{drawer_storage_episode, Closure};
use knowdemo::dataset::{DatasetWriter, Episode, ImageFormat, RgbImage};

/// A deterministic value in [0, 1) from a few integers.
fn hash(a: u32, b: u32, c: u32) -> f64 {
    let mut h =
        a.wrapping_mul(0x9E37_79B1) ^ b.wrapping_mul(0x85EB_CA77) ^ c.wrapping_mul(0xC2B2_AE3D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    f64::from(h) / f64::from(u32::MAX)
}

/// A photo-like frame: wood-like stripes and blotches, noise, and a disc at `(cx, cy)`.
fn frame(seed: u32, k: u32, side: u32, cx: f64, cy: f64) -> RgbImage {
    let s = f64::from(side);
    let mut data = Vec::with_capacity((side * side * 3) as usize);
    for y in 0..side {
        for x in 0..side {
            let (fx, fy) = (f64::from(x) / s, f64::from(y) / s);
            let grain = (fx * 40.0 + (fy * 7.0 + f64::from(seed)).sin() * 3.0).sin();
            let blotch = ((fx * 5.0).sin() * (fy * 4.0 + 1.0).cos()).abs();
            let disc = (f64::from(x) - cx).powi(2) + (f64::from(y) - cy).powi(2) < 196.0;
            for (channel, base) in [150.0, 110.0, 80.0].into_iter().enumerate() {
                let noise = 8.0 * (hash(x + side * y, k, channel as u32 + 3 * seed) - 0.5);
                let v = if disc {
                    [200.0, 30.0, 35.0][channel] + noise
                } else {
                    base + 25.0 * grain + 30.0 * blotch + noise
                };
                data.push(v.clamp(0.0, 255.0) as u8);
            }
        }
    }
    RgbImage {
        width: side,
        height: side,
        data,
    }
}

fn episode(e: u32, frames: usize, side: u32) -> Episode {
    let mut episode = drawer_storage_episode(frames, Closure::PanelPush, side, side);
    let t = frames as f64;
    for (k, f) in episode.frames.iter_mut().enumerate() {
        let s = k as f64 / t;
        // open (grasp) closes in [1/6, 1/3), insert (grasp) in [1/2, 2/3); close is a push.
        f.action.gripper_close =
            (1.0 / 6.0..1.0 / 3.0).contains(&s) || (0.5..2.0 / 3.0).contains(&s);
        let (cx, cy) = (30.0 + 150.0 * s, 150.0 - 20.0 * (k as f64 / 6.0).sin());
        f.image = Some(frame(
            e,
            k as u32,
            side,
            cx * f64::from(side) / 224.0,
            cy * f64::from(side) / 224.0,
        ));
    }
    episode
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        eprintln!("usage: bench_export_dataset DIR [episodes] [frames] [width] [png]");
        std::process::exit(2);
    };
    let number =
        |i: usize, default: usize| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(default);
    let (episodes, frames, side) = (number(1, 100), number(2, 80), number(3, 224) as u32);
    let format = if args.get(4).is_some_and(|a| a == "png") {
        ImageFormat::Png
    } else {
        ImageFormat::Jpeg
    };
    let mut writer = DatasetWriter::open(&dir)?.with_image_format(format);
    let (mut mcap, mut png, mut jpeg, mut images) = (0u64, 0u64, 0u64, 0u64);
    let mut worst_psnr = f64::INFINITY;
    for e in 0..episodes {
        let episode = episode(e as u32, frames, side);
        if e < 2 {
            for f in &episode.frames {
                if let Some(image) = &f.image {
                    png += image_codec::encode(image, ImageFormat::Png)?.len() as u64;
                    let bytes = image_codec::encode(image, ImageFormat::Jpeg)?;
                    jpeg += bytes.len() as u64;
                    let back = image_codec::decode(&bytes, "jpeg")?;
                    worst_psnr = worst_psnr.min(image_codec::psnr(&image.data, &back.data));
                    images += 1;
                }
            }
        }
        mcap += writer.add(&episode)?.size_bytes;
    }
    let total = (episodes * frames) as f64;
    let per = |bytes: u64| bytes as f64 / images.max(1) as f64;
    println!(
        "{}",
        serde_json::json!({
            "episodes": episodes,
            "frames": episodes * frames,
            "image_format": format.as_str(),
            "mcap_bytes_per_frame": (mcap as f64 / total).round(),
            "raw_bytes_per_image": u64::from(side) * u64::from(side) * 3,
            "png_bytes_per_image": per(png).round(),
            "jpeg_bytes_per_image": per(jpeg).round(),
            "jpeg_min_psnr_db": (worst_psnr * 10.0).round() / 10.0,
        })
    );
    Ok(())
}
