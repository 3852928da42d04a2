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
}

impl Background {
    /// The background `path` for `camera` (its intrinsics are the photo's): the file must decode as an
    /// 8-bit RGB PNG or a JPEG of exactly the camera's width x height. The error says what is wrong, for
    /// the caller to place at its field or flag.
    pub fn for_camera(path: &Path, camera: &Camera) -> Result<Background, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let format = if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            "png"
        } else if bytes.starts_with(&[0xff, 0xd8]) {
            "jpeg"
        } else {
            return Err(format!("{}: neither a PNG nor a JPEG", path.display()));
        };
        let (width, height) =
            decode_size(&bytes, format).map_err(|e| format!("{}: {e}", path.display()))?;
        if (width, height) != (camera.width, camera.height) {
            return Err(format!(
                "{} is {}x{} pixels; the camera's image is {}x{} (the photo must be taken by the camera)",
                path.display(),
                width,
                height,
                camera.width,
                camera.height
            ));
        }
        let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        Ok(Background {
            path,
            width: camera.width,
            height: camera.height,
            fx: camera.fx,
            fy: camera.fy,
            cx: camera.cx,
            cy: camera.cy,
        })
    }
}

/// The size of a PNG (8-bit RGB) or JPEG image, decoding it whole so that a truncated or corrupt file is
/// refused here rather than in the bridge.
fn decode_size(bytes: &[u8], format: &str) -> Result<(u32, u32), String> {
    if format == "png" {
        let mut reader = png::Decoder::new(bytes)
            .read_info()
            .map_err(|e| format!("PNG: {e}"))?;
        let mut data = vec![0; reader.output_buffer_size()];
        let info = reader
            .next_frame(&mut data)
            .map_err(|e| format!("PNG: {e}"))?;
        if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
            return Err(format!(
                "PNG: {:?} {:?}, expected 8-bit RGB",
                info.color_type, info.bit_depth
            ));
        }
        return Ok((info.width, info.height));
    }
    let options = zune_jpeg::zune_core::options::DecoderOptions::default()
        .jpeg_set_out_colorspace(zune_jpeg::zune_core::colorspace::ColorSpace::RGB);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(bytes, options);
    decoder.decode().map_err(|e| format!("JPEG: {e:?}"))?;
    let (w, h) = decoder
        .dimensions()
        .ok_or_else(|| "JPEG: no dimensions".to_owned())?;
    Ok((w as u32, h as u32))
}
