//! `knowdemo track VIDEO --camera CAMERA.json --markers MARKERS.json --out TASK_DIR/motion/`: 6-D pose
//! tracks of marker-carrying objects (and rigid parts) from a video, one `knowdemo.pose_track/1` file per
//! object; and `knowdemo track --calibrate VIDEO --board COLSxROWS --square-m F --out CAMERA.json`: the camera
//! file from a checkerboard video. Both run in the Python bridge (OpenCV, PyAV); bad input exits 2 with the
//! file and field, and no file is written.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::backend::track::VideoCallError;
use crate::backend::Backend;
use crate::cli::InputError;

/// Arguments of `knowdemo track`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The video to track (any format FFmpeg decodes).
    #[arg(required_unless_present = "calibrate", conflicts_with = "calibrate")]
    pub video: Option<PathBuf>,
    /// The camera file (`knowdemo.camera/1`: intrinsics, distortion, optional world_from_camera).
    #[arg(long, required_unless_present = "calibrate")]
    pub camera: Option<PathBuf>,
    /// The marker file (`knowdemo.markers/1`: which marker sits where on which object).
    #[arg(long, required_unless_present = "calibrate")]
    pub markers: Option<PathBuf>,
    /// Where to write: the tracks' folder (one `<track>.json` each), or with --calibrate the camera file.
    #[arg(long)]
    pub out: PathBuf,
    /// A scene file (or task folder) whose entities and parts the marker file's objects must name.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Centred moving average over this odd number of samples, within runs of consecutive frames
    /// (1: none). Recorded in each track's `tracker` field.
    #[arg(long, default_value_t = 1)]
    pub smooth: u32,
    /// Poses whose RMS corner reprojection error exceeds this (pixels) become gaps.
    #[arg(long)]
    pub max_reprojection_px: Option<f64>,
    /// Calibrate the camera from this checkerboard video instead (writes --out as a camera file).
    #[arg(long, value_name = "VIDEO")]
    pub calibrate: Option<PathBuf>,
    /// With --calibrate: the board's inner corners, COLSxROWS (squares minus one along each side).
    #[arg(long, requires = "calibrate")]
    pub board: Option<String>,
    /// With --calibrate: the edge of one board square, metres.
    #[arg(long, requires = "calibrate")]
    pub square_m: Option<f64>,
}

fn input(message: String) -> anyhow::Error {
    anyhow::Error::new(InputError(message))
}

/// Maps a bridge error: bad input is exit 2, a fault exit 1.
pub(crate) fn video_error(e: VideoCallError) -> anyhow::Error {
    match e {
        VideoCallError::Input { message, .. } => input(message),
        other => anyhow::Error::new(other),
    }
}

/// `COLSxROWS` as two integers >= 2.
fn parse_board(s: &str) -> Option<[u32; 2]> {
    let (c, r) = s.split_once(['x', 'X'])?;
    let (c, r) = (c.trim().parse::<u32>().ok()?, r.trim().parse::<u32>().ok()?);
    (c >= 2 && r >= 2).then_some([c, r])
}

/// Runs tracking or calibration.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(video) = &args.calibrate {
        return calibrate(video, &args);
    }
    let (Some(video), Some(camera), Some(markers)) = (&args.video, &args.camera, &args.markers)
    else {
        return Err(input(
            "track needs VIDEO, --camera and --markers (or --calibrate VIDEO)".into(),
        ));
    };
    if args.smooth == 0 || args.smooth % 2 == 0 {
        return Err(input(format!(
            "--smooth must be an odd number of samples (1 = none), got {}",
            args.smooth
        )));
    }
    let mut options = serde_json::Map::new();
    options.insert("smoothing_window".into(), args.smooth.into());
    if let Some(px) = args.max_reprojection_px {
        if !(px.is_finite() && px > 0.0) {
            return Err(input(format!(
                "--max-reprojection-px must be a positive number of pixels, got {px}"
            )));
        }
        options.insert("max_reprojection_px".into(), px.into());
    }
    if let Some(scene) = &args.scene {
        let index = crate::cli::scene::load(scene)?;
        let known: BTreeMap<String, Vec<String>> = index
            .entities()
            .iter()
            .map(|e| (e.id.clone(), e.asset.parts.keys().cloned().collect()))
            .collect();
        options.insert("known_objects".into(), serde_json::to_value(known)?);
    }
    let backend = Backend::start().context("starting the Python bridge")?;
    let out = backend
        .track_video(
            video,
            camera,
            markers,
            &args.out,
            serde_json::Value::Object(options),
        )
        .map_err(video_error)?;
    println!(
        "{:<16} {:>8} {:>5} {:>14} {:>12} {:>9}",
        "track", "samples", "gaps", "frames w/o pose", "median px", "max px"
    );
    for (id, t) in &out.tracks {
        println!(
            "{id:<16} {:>8} {:>5} {:>14} {:>12.3} {:>9.3}",
            t.samples,
            t.gaps,
            t.frames_without_pose,
            t.median_reprojection_px,
            t.max_reprojection_px
        );
    }
    for f in &out.files {
        println!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn calibrate(video: &std::path::Path, args: &Args) -> anyhow::Result<ExitCode> {
    let Some(board) = args.board.as_deref() else {
        return Err(input("--calibrate needs --board COLSxROWS".into()));
    };
    let Some(inner) = parse_board(board) else {
        return Err(input(format!(
            "--board must be COLSxROWS of inner corners, each >= 2 (e.g. 9x6), got {board:?}"
        )));
    };
    let Some(square_m) = args.square_m.filter(|s| s.is_finite() && *s > 0.0) else {
        return Err(input(
            "--calibrate needs --square-m, the edge of one square in metres (> 0)".into(),
        ));
    };
    let backend = Backend::start().context("starting the Python bridge")?;
    let camera = backend
        .calibrate_camera(video, inner, square_m, &args.out)
        .map_err(video_error)?;
    let rms = camera
        .pointer("/calibration/rms_px")
        .and_then(|v| v.as_f64());
    let views = camera
        .pointer("/calibration/views")
        .and_then(|v| v.as_u64());
    println!(
        "calibrated from {} views, RMS reprojection error {} px",
        views.map_or("?".into(), |v| v.to_string()),
        rms.map_or("?".into(), |v| format!("{v:.3}"))
    );
    println!("wrote {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    #[test]
    fn boards_parse_as_columns_by_rows() {
        assert_eq!(super::parse_board("9x6"), Some([9, 6]));
        assert_eq!(super::parse_board("7X5"), Some([7, 5]));
        assert_eq!(super::parse_board("1x6"), None);
        assert_eq!(super::parse_board("nine"), None);
    }
}
