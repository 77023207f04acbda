//! RGB PNGs and 16-bit depth PNGs.
//!
//! Depth PNG: one 16-bit grey channel, the z-depth in **millimetres** (RealSense's own
//! storage unit, [`DEPTH_SCALE_M`] metres per unit), `0` = no return. Writing rounds to
//! the nearest millimetre (so the round trip error is at most 0.5 mm); a return closer than
//! 0.5 mm is written as 1 mm rather than vanishing; a depth beyond 65.535 m, NaN, infinite
//! or `<= 0` is written as 0.

use crate::atomic::{read_bytes, write_atomic};
use crate::error::{DataError, Result};
use crate::view::{DepthMap, RgbImage};
use image::{ImageBuffer, ImageFormat, Luma, Rgb};
use std::io::Cursor;
use std::path::Path;

/// Metres per depth-PNG unit.
pub const DEPTH_SCALE_M: f64 = 0.001;

fn encode_png<P: image::Pixel<Subpixel = S> + image::PixelWithColorType, S: image::Primitive>(
    img: &ImageBuffer<P, Vec<S>>,
    path: &Path,
) -> Result<Vec<u8>>
where
    [S]: image::EncodableLayout,
{
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, ImageFormat::Png)
        .map_err(|e| DataError::png(path, e))?;
    Ok(buf.into_inner())
}

/// Deflate's largest compression ratio (1032:1): no honest PNG decodes to more than this
/// many bytes per byte of file.
const DEFLATE_MAX_RATIO: u64 = 1032;

fn decode_png(path: &Path) -> Result<image::DynamicImage> {
    let bytes = read_bytes(path)?;
    let mut reader = image::ImageReader::with_format(Cursor::new(&bytes), ImageFormat::Png);
    // The decoder allocates the whole image from the header's width and height before it
    // reads a pixel; bounding that by the file's own size keeps a 60-byte file claiming
    // 16384 x 16384 from allocating a gigabyte (image's default limit is 512 MiB).
    let mut limits = image::Limits::default();
    let by_size = (bytes.len() as u64)
        .saturating_mul(DEFLATE_MAX_RATIO)
        .saturating_add(1 << 16);
    limits.max_alloc = Some(limits.max_alloc.map_or(by_size, |m| m.min(by_size)));
    reader.limits(limits);
    reader.decode().map_err(|e| DataError::png(path, e))
}

/// Writes an 8-bit RGB PNG atomically.
pub fn write_rgb_png(path: &Path, rgb: &RgbImage) -> Result<()> {
    let img: ImageBuffer<Rgb<u8>, Vec<u8>> =
        ImageBuffer::from_raw(rgb.width, rgb.height, rgb.data.clone()).ok_or_else(|| {
            DataError::png(
                path,
                format!(
                    "{} bytes is not {} x {} x 3",
                    rgb.data.len(),
                    rgb.width,
                    rgb.height
                ),
            )
        })?;
    write_atomic(path, &encode_png(&img, path)?)
}

/// Reads an RGB PNG (RGBA and grey are converted; 16-bit is reduced to 8-bit).
pub fn read_rgb_png(path: &Path) -> Result<RgbImage> {
    let img = decode_png(path)?.into_rgb8();
    let (w, h) = img.dimensions();
    Ok(RgbImage {
        width: w,
        height: h,
        data: img.into_raw(),
    })
}

/// Metres -> depth-PNG units (see the module docs).
pub fn depth_to_mm(d: f32) -> u16 {
    if !(d.is_finite() && d > 0.0) {
        return 0;
    }
    let mm = (d as f64 / DEPTH_SCALE_M).round();
    if mm > u16::MAX as f64 {
        0
    } else {
        mm.max(1.0) as u16
    }
}

/// Depth-PNG units -> metres (0 -> NaN, "no return").
pub fn mm_to_depth(mm: u16) -> f32 {
    if mm == 0 {
        f32::NAN
    } else {
        (mm as f64 * DEPTH_SCALE_M) as f32
    }
}

/// Writes a 16-bit millimetre depth PNG atomically.
pub fn write_depth_png(path: &Path, depth: &DepthMap) -> Result<()> {
    let mm: Vec<u16> = depth.metres.iter().map(|&d| depth_to_mm(d)).collect();
    let img: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(depth.width, depth.height, mm).ok_or_else(|| {
            DataError::png(
                path,
                format!(
                    "{} values is not {} x {}",
                    depth.metres.len(),
                    depth.width,
                    depth.height
                ),
            )
        })?;
    write_atomic(path, &encode_png(&img, path)?)
}

/// Reads a 16-bit depth PNG into metres (NaN = no return). An 8-bit PNG is refused: it
/// cannot hold millimetres and is almost certainly a visualisation, not data.
pub fn read_depth_png(path: &Path) -> Result<DepthMap> {
    let img = decode_png(path)?;
    let img = match img {
        image::DynamicImage::ImageLuma16(i) => i,
        other => {
            return Err(DataError::png(
                path,
                format!(
                    "depth PNG must be 16-bit grey (millimetres), got {:?}",
                    other.color()
                ),
            ));
        }
    };
    let (w, h) = img.dimensions();
    Ok(DepthMap {
        width: w,
        height: h,
        metres: img.into_raw().into_iter().map(mm_to_depth).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_round_trip_quantises_to_mm() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let vals = vec![
            0.0,
            f32::NAN,
            -1.0,
            0.0004,
            0.4567,
            1.2344,
            65.535,
            70.0,
            f32::INFINITY,
            0.0015,
        ];
        let d = DepthMap::new(5, 2, vals.clone()).unwrap();
        write_depth_png(&p, &d).unwrap();
        let back = read_depth_png(&p).unwrap();
        assert_eq!((back.width, back.height), (5, 2));
        let want = [
            f32::NAN,
            f32::NAN,
            f32::NAN,
            0.001,
            0.457,
            1.234,
            65.535,
            f32::NAN,
            f32::NAN,
            0.002,
        ];
        for (i, (a, b)) in back.metres.iter().zip(want).enumerate() {
            assert!(a == &b || (a.is_nan() && b.is_nan()), "{i}: {a} vs {b}");
        }
        for (a, v) in back.metres.iter().zip(&vals) {
            if a.is_finite() && *v < 65.6 && *v > 0.001 {
                assert!((a - v).abs() <= 0.0005 + 1e-6);
            }
        }
    }

    #[test]
    fn rgb_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        let rgb = RgbImage::new(3, 2, (0..18).collect()).unwrap();
        write_rgb_png(&p, &rgb).unwrap();
        assert_eq!(read_rgb_png(&p).unwrap(), rgb);
        // An 8-bit image is not a depth map.
        let e = read_depth_png(&p).unwrap_err().to_string();
        assert!(e.contains("c.png") && e.contains("16-bit"), "{e}");
        std::fs::write(&p, b"\x89PNG\r\n\x1a\nbroken").unwrap();
        let e = read_rgb_png(&p).unwrap_err().to_string();
        assert!(e.contains("c.png") && e.contains("PNG"), "{e}");
        let e = read_rgb_png(&dir.path().join("nope.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope.png"), "{e}");
    }
}
