//! Pictures for people: colour-mapped depth, boxes drawn on RGB, PNG saving (docs images,
//! debugging). Not part of the dataset format (that is the data crate's).

use std::path::Path;

use motdetr_geometry::BoxXywh;

/// Depth (m, NaN = none) -> RGB with the turbo colour map over `[near, far]`; no return is
/// black.
pub fn depth_to_rgb(depth: &[f32], near: f32, far: f32) -> Vec<u8> {
    let mut out = Vec::with_capacity(depth.len() * 3);
    for &d in depth {
        if !d.is_finite() || d <= 0.0 {
            out.extend_from_slice(&[0, 0, 0]);
            continue;
        }
        let t = ((d - near) / (far - near)).clamp(0.0, 1.0) as f64;
        out.extend_from_slice(&turbo(t));
    }
    out
}

/// Google's Turbo colour map (polynomial approximation by its author, public domain).
fn turbo(x: f64) -> [u8; 3] {
    let r = 0.13572138
        + x * (4.61539260
            + x * (-42.66032258 + x * (132.13108234 + x * (-152.94239396 + x * 59.28637943))));
    let g = 0.09140261
        + x * (2.19418839
            + x * (4.84296658 + x * (-14.18503333 + x * (4.27729857 + x * 2.82956604))));
    let b = 0.10667330
        + x * (12.64194608
            + x * (-60.58204836 + x * (110.36276771 + x * (-89.90310912 + x * 27.34824973))));
    [r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Draws box outlines (pixel-edge convention, `thickness` pixels, inside the box) on an RGB
/// image of `width x height`.
pub fn draw_boxes(
    rgb: &mut [u8],
    width: u32,
    height: u32,
    boxes: &[(BoxXywh, [u8; 3])],
    thickness: u32,
) {
    let (w, h) = (width as i64, height as i64);
    for (b, colour) in boxes {
        let x0 = b.x.floor() as i64;
        let y0 = b.y.floor() as i64;
        let x1 = (b.x + b.w).ceil() as i64 - 1;
        let y1 = (b.y + b.h).ceil() as i64 - 1;
        let mut put = |x: i64, y: i64| {
            if x >= 0 && y >= 0 && x < w && y < h {
                let i = ((y * w + x) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(colour);
            }
        };
        for k in 0..thickness as i64 {
            for x in x0..=x1 {
                put(x, y0 + k);
                put(x, y1 - k);
            }
            for y in y0..=y1 {
                put(x0 + k, y);
                put(x1 - k, y);
            }
        }
    }
}

/// Writes an 8-bit RGB PNG (through a temporary file, then renamed).
pub fn save_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("png.tmp");
    image::save_buffer_with_format(
        &tmp,
        rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(std::io::Error::other)?;
    std::fs::rename(&tmp, path)
}
