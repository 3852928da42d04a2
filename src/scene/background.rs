//! A camera's background photo ([`Background`]): checked when the scene file (or `--background`) names it;
//! the bridge reads the pixels.

use std::path::{Path, PathBuf};

use super::index::Camera;

/// A camera's background: a photo of the real workspace from the camera's pose with the movable objects
/// removed (docs/scene-format.md). Renders of the robot and the drawn entities are composited over it
/// from Drake's label image; a camera of other intrinsics at the same pose (a square recording camera)
/// sees the photo resampled through the photo's own intrinsics, kept here.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Background {
    /// The image file (8-bit RGB PNG or JPEG), as resolved against the scene file's folder.
    pub path: PathBuf,
    /// The photo's size in pixels (the scene camera's).
    pub width: u32,
    pub height: u32,
    /// The intrinsics the photo was taken with (pixels): the scene camera's.
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// The SHA-256 of the file's bytes (lower-case hex): a run's identity names the photo by it.
    #[serde(skip)]
    pub sha256: String,
}

impl Background {
    /// The background `path` for `camera` (its intrinsics are the photo's): the file must decode as an
    /// 8-bit RGB PNG or a JPEG of exactly the camera's width x height. The error says what is wrong, for
    /// the caller to place at its field or flag.
    pub fn for_camera(path: &Path, camera: &Camera) -> Result<Background, String> {
        let bytes = crate::fsutil::read_limited(path, crate::fsutil::MAX_INPUT_BYTES)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let format = if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            "png"
        } else if bytes.starts_with(&[0xff, 0xd8]) {
            "jpeg"
        } else {
            return Err(format!("{}: neither a PNG nor a JPEG", path.display()));
        };
        check_image(&bytes, format, (camera.width, camera.height)).map_err(|e| match e {
            ImageIssue::Size(w, h) => format!(
                "{} is {w}x{h} pixels; the camera's image is {}x{} (the photo must be taken by the camera)",
                path.display(),
                camera.width,
                camera.height
            ),
            ImageIssue::Bad(e) => format!("{}: {e}", path.display()),
        })?;
        let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let sha256 = {
            use sha2::{Digest, Sha256};
            Sha256::digest(&bytes)
                .iter()
                .map(|x| format!("{x:02x}"))
                .collect()
        };
        Ok(Background {
            path,
            width: camera.width,
            height: camera.height,
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
            sha256,
        })
    }
}

enum ImageIssue {
    /// Another size than expected (width, height).
    Size(u32, u32),
    /// Not a decodable image of the accepted kinds.
    Bad(String),
}

/// Checks a PNG (8-bit RGB) or JPEG image: its header's size is `expected` (checked before any pixel is
/// decoded, so a huge declared size allocates nothing), and it decodes whole, so that a truncated or
/// corrupt file is refused here rather than in the bridge.
fn check_image(bytes: &[u8], format: &str, expected: (u32, u32)) -> Result<(), ImageIssue> {
    let bad = ImageIssue::Bad;
    if format == "png" {
        let mut reader = png::Decoder::new(bytes)
            .read_info()
            .map_err(|e| bad(format!("PNG: {e}")))?;
        let (w, h) = (reader.info().width, reader.info().height);
        if (w, h) != expected {
            return Err(ImageIssue::Size(w, h));
        }
        let mut data = vec![0; reader.output_buffer_size()];
        let info = reader
            .next_frame(&mut data)
            .map_err(|e| bad(format!("PNG: {e}")))?;
        if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
            return Err(bad(format!(
                "PNG: {:?} {:?}, expected 8-bit RGB",
                info.color_type, info.bit_depth
            )));
        }
        return Ok(());
    }
    let options = zune_jpeg::zune_core::options::DecoderOptions::default()
        .jpeg_set_out_colorspace(zune_jpeg::zune_core::colorspace::ColorSpace::RGB);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(bytes, options);
    decoder
        .decode_headers()
        .map_err(|e| bad(format!("JPEG: {e:?}")))?;
    let (w, h) = decoder
        .dimensions()
        .ok_or_else(|| bad("JPEG: no dimensions".to_owned()))?;
    if (w, h) != (expected.0 as usize, expected.1 as usize) {
        return Err(ImageIssue::Size(w as u32, h as u32));
    }
    decoder.decode().map_err(|e| bad(format!("JPEG: {e:?}")))?;
    Ok(())
}
