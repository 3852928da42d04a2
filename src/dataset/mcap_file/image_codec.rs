//! Image compression of the `/camera/image` channel: JPEG (the default) or PNG bytes of an [`RgbImage`],
//! as Foxglove's `CompressedImage` carries them, and back.

use crate::dataset::episode::RgbImage;

/// How the writer stores images (`CompressedImage.format`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum ImageFormat {
    /// Baseline JPEG at [`JPEG_QUALITY`], no chroma subsampling (4:4:4).
    #[default]
    Jpeg,
    /// Lossless PNG (8-bit RGB).
    Png,
}

impl ImageFormat {
    /// The `CompressedImage.format` string.
    pub fn as_str(self) -> &'static str {
        match self {
            ImageFormat::Jpeg => "jpeg",
            ImageFormat::Png => "png",
        }
    }
}

/// JPEG quality (1-100) of recorded images. At 90 with 4:4:4 colour a 224x224 photo-like frame keeps
/// about 42 dB PSNR (the export's H.264 re-encode then stays above the 35 dB a training frame must keep)
/// at a fraction of the raw 147 KB; `scripts/bench-export` prints the bytes per frame.
pub const JPEG_QUALITY: u8 = 90;

/// The compressed bytes of `image` in `format`.
pub fn encode(image: &RgbImage, format: ImageFormat) -> Result<Vec<u8>, String> {
    let (w, h) = (image.width, image.height);
    if image.data.len() as u64 != u64::from(w) * u64::from(h) * 3 {
        return Err(format!(
            "{} bytes is not a {w}x{h} rgb8 image",
            image.data.len()
        ));
    }
    let mut out = Vec::new();
    match format {
        ImageFormat::Jpeg => {
            let (w16, h16) = match (u16::try_from(w), u16::try_from(h)) {
                (Ok(a), Ok(b)) => (a, b),
                _ => return Err(format!("{w}x{h} is too large for JPEG")),
            };
            let mut encoder = jpeg_encoder::Encoder::new(&mut out, JPEG_QUALITY);
            encoder.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_4_4);
            encoder
                .encode(&image.data, w16, h16, jpeg_encoder::ColorType::Rgb)
                .map_err(|e| format!("JPEG: {e}"))?;
        }
        ImageFormat::Png => {
            let mut encoder = png::Encoder::new(&mut out, w, h);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            encoder.set_compression(png::Compression::Fast);
            let mut writer = encoder.write_header().map_err(|e| format!("PNG: {e}"))?;
            writer
                .write_image_data(&image.data)
                .map_err(|e| format!("PNG: {e}"))?;
            writer.finish().map_err(|e| format!("PNG: {e}"))?;
        }
    }
    Ok(out)
}

/// The image in `bytes` (`format` as `CompressedImage.format` names it: `jpeg` or `png`).
pub fn decode(bytes: &[u8], format: &str) -> Result<RgbImage, String> {
    match format {
        "jpeg" | "jpg" => {
            let options = zune_jpeg::zune_core::options::DecoderOptions::default()
                .jpeg_set_out_colorspace(zune_jpeg::zune_core::colorspace::ColorSpace::RGB);
            let mut decoder = zune_jpeg::JpegDecoder::new_with_options(bytes, options);
            let data = decoder.decode().map_err(|e| format!("JPEG: {e:?}"))?;
            let (w, h) = decoder
                .dimensions()
                .ok_or_else(|| "JPEG: no dimensions".to_owned())?;
            rgb(w, h, data)
        }
        "png" => {
            let decoder = png::Decoder::new(bytes);
            let mut reader = decoder.read_info().map_err(|e| format!("PNG: {e}"))?;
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
            data.truncate(info.buffer_size());
            rgb(info.width as usize, info.height as usize, data)
        }
        other => Err(format!("unknown image format `{other}` (jpeg or png)")),
    }
}

fn rgb(width: usize, height: usize, data: Vec<u8>) -> Result<RgbImage, String> {
    if data.len() != width * height * 3 {
        return Err(format!(
            "{} bytes decoded for {width}x{height} rgb8",
            data.len()
        ));
    }
    let (Ok(width), Ok(height)) = (u32::try_from(width), u32::try_from(height)) else {
        return Err(format!("{width}x{height} is too large"));
    };
    Ok(RgbImage {
        width,
        height,
        data,
    })
}

/// Peak signal-to-noise ratio of two 8-bit images of the same size, dB (infinite when equal).
pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum::<f64>()
        / a.len().max(1) as f64;
    10.0 * (255.0f64.powi(2) / mse).log10()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(width: u32, height: u32) -> RgbImage {
        RgbImage {
            width,
            height,
            data: (0..width * height)
                .flat_map(|p| {
                    let (x, y) = (p % width, p / width);
                    [(x * 255 / width) as u8, (y * 255 / height) as u8, 128]
                })
                .collect(),
        }
    }

    #[test]
    fn png_round_trips_exactly_and_jpeg_closely() {
        let image = gradient(48, 32);
        let png = encode(&image, ImageFormat::Png).unwrap();
        assert_eq!(decode(&png, "png").unwrap(), image);
        let jpeg = encode(&image, ImageFormat::Jpeg).unwrap();
        let back = decode(&jpeg, "jpeg").unwrap();
        assert_eq!((back.width, back.height), (48, 32));
        let worst = image
            .data
            .iter()
            .zip(&back.data)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap();
        assert!(worst <= 8, "JPEG differs by up to {worst}");
        assert!(jpeg.len() < image.data.len() / 4, "{} bytes", jpeg.len());
    }

    #[test]
    fn bad_bytes_and_formats_are_errors() {
        assert!(decode(b"not a jpeg", "jpeg").is_err());
        assert!(decode(b"not a png", "png").is_err());
        assert!(decode(b"", "webp")
            .unwrap_err()
            .contains("unknown image format"));
        let short = RgbImage {
            width: 4,
            height: 4,
            data: vec![0; 5],
        };
        assert!(encode(&short, ImageFormat::Jpeg).is_err());
    }
}
