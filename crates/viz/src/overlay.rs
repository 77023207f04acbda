//! Detection and track overlays: boxes drawn on an RGB view, coloured by track id, each with a
//! short label ("7", "7 0.93") on a filled tag, for eyeballing a tracker or a detector.
//!
//! Why hand-drawn rectangles and `ab_glyph` text: the boxes are two-pixel axis-aligned
//! borders, a few lines of exact integer code whose pixels the tests can predict (a drawing
//! library's anti-aliased strokes could not be checked pixel by pixel). Labels need a real
//! font to stay readable at any image size; `ab_glyph` is already in the build for the plots
//! (plotters' font rasteriser), and the font is DejaVu Sans Bold embedded by the `dejavu`
//! crate, so no system font or library is needed. `imageproc` would bring rayon-heavy
//! generics and its own font stack for the same result; `embedded-graphics` mono fonts are
//! fixed pixel sizes that look tiny on 1280 x 720 views.
//!
//! Everything is deterministic: the colour of an id is a pure function of the id, and the
//! same image and boxes give the same pixels.

use crate::error::VizError;
use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use motdetr_data::RgbImage;
use motdetr_geometry::BoxXywh;
use std::path::Path;
use std::sync::OnceLock;

/// One box to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlayBox {
    /// Top-left corner and size in pixels (COCO / MOTChallenge convention).
    pub bbox: BoxXywh,
    /// Track id; `None` (an untracked detection) is drawn in white.
    pub id: Option<i64>,
    /// Text of the tag above the box, e.g. `"7"` or `"7 0.93"`; empty draws no tag.
    pub label: String,
}

/// Border width in pixels, drawn inside the box so the box's outer edge is exact.
pub const LINE_PX: i64 = 2;
/// Padding between the tag's edge and its text, in pixels.
const TAG_PAD_X: i64 = 3;
const TAG_PAD_Y: i64 = 1;

/// The colour of track `id`: hue steps by the golden ratio (Fibonacci hashing of the id, in
/// exact integer arithmetic, so huge or negative ids work too), which keeps consecutive ids
/// far apart on the colour wheel; saturated and bright to stand out on foliage. `None` is
/// white.
pub fn id_colour(id: Option<i64>) -> [u8; 3] {
    let Some(id) = id else {
        return [255, 255, 255];
    };
    // 2^64 / golden ratio; the top 24 bits of the product are frac(id * 0.618...) * 2^24.
    let h = (id as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
    hsv_to_rgb(h as f64 / (1u64 << 24) as f64, 0.85, 0.95)
}

/// HSV (each in `[0, 1]`) to 8-bit RGB.
fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [u8; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let sector = (h6.floor() as i64).rem_euclid(6);
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match sector {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    let u = |c: f64| (c * 255.0).round().clamp(0.0, 255.0) as u8;
    [u(r), u(g), u(b)]
}

/// Black or white text, whichever reads better on `bg` (Rec. 601 luma).
fn text_colour(bg: [u8; 3]) -> [u8; 3] {
    let luma = 0.299 * bg[0] as f64 + 0.587 * bg[1] as f64 + 0.114 * bg[2] as f64;
    if luma > 140.0 {
        [0, 0, 0]
    } else {
        [255, 255, 255]
    }
}

/// DejaVu Sans (`bold = false`) or DejaVu Sans Bold, parsed once; `None` only if the
/// embedded font failed to parse, which the tests rule out.
fn font(bold: bool) -> Option<&'static FontRef<'static>> {
    static REGULAR: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    static BOLD: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    let (cell, bytes) = if bold {
        (&BOLD, dejavu::sans::bold())
    } else {
        (&REGULAR, dejavu::sans::regular())
    };
    cell.get_or_init(|| FontRef::try_from_slice(bytes).ok())
        .as_ref()
}

/// Width (advances + kerning) and height (ascent - descent) of `text` at `px`, in pixels.
fn text_size(font: &FontRef<'_>, px: f32, text: &str) -> (f32, f32) {
    let f = font.as_scaled(PxScale::from(px));
    let mut w = 0.0f32;
    let mut prev = None;
    for c in text.chars() {
        let g = f.glyph_id(c);
        if let Some(p) = prev {
            w += f.kern(p, g);
        }
        w += f.h_advance(g);
        prev = Some(g);
    }
    (w, f.ascent() - f.descent())
}

/// Width of `text` in DejaVu Sans at `px`, in pixels (0 if the font is missing).
pub(crate) fn text_width(text: &str, px: f32) -> f32 {
    font(false).map_or(0.0, |f| text_size(f, px, text).0)
}

/// Rasterises `text` at `px` with its box's top-left at `(0, 0)` (the baseline at the
/// ascent), calling `put(u, v, coverage)` for every inked pixel. Glyphs are placed at their
/// outline bounds, side bearings included. (plotters 0.3.7's own `ab_glyph` text drops the
/// left side bearing, so "Tr" collide and "mAP" reads "m AP"; the plots draw their titles,
/// axis names and legend with this instead.)
fn raster(font: &FontRef<'_>, px: f32, text: &str, mut put: impl FnMut(i64, i64, f32)) {
    let f = font.as_scaled(PxScale::from(px));
    let mut x = 0.0f32;
    let mut prev = None;
    for c in text.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            x += f.kern(p, id);
        }
        prev = Some(id);
        let glyph = id.with_scale_and_position(px, point(x, f.ascent()));
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            let (gx, gy) = (b.min.x as i64, b.min.y as i64);
            outline.draw(|dx, dy, cov| put(gx + dx as i64, gy + dy as i64, cov));
        }
        x += f.h_advance(id);
    }
}

/// One line of text for [`draw_text`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TextLine {
    pub text: String,
    pub px: f32,
    pub colour: [u8; 3],
    pub bold: bool,
    /// Anchor pixel: the text box's centre, or its left-middle when `left_aligned`.
    pub at: (f64, f64),
    pub left_aligned: bool,
    /// Rotated a quarter turn anticlockwise (reads bottom to top: a y-axis name).
    pub vertical: bool,
}

/// Draws `line` anti-aliased onto an RGB buffer of `width x height` (clipped; a buffer of
/// the wrong length is left alone).
pub(crate) fn draw_text(data: &mut [u8], width: u32, height: u32, line: &TextLine) {
    if data.len() != width as usize * height as usize * 3 || line.text.is_empty() {
        return;
    }
    let Some(font) = font(line.bold) else {
        return;
    };
    let mut canvas = Canvas {
        w: width as i64,
        h: height as i64,
        data,
    };
    let (tw, th) = text_size(font, line.px, &line.text);
    // Offsets of the text box's top-left from the anchor, along and across the text.
    let du = if line.left_aligned {
        0.0
    } else {
        -tw as f64 / 2.0
    };
    let dv = -th as f64 / 2.0;
    let (ax, ay) = line.at;
    raster(font, line.px, &line.text, |u, v, cov| {
        let (u, v) = (u as f64 + du, v as f64 + dv);
        let (x, y) = if line.vertical {
            (ax + v, ay - u)
        } else {
            (ax + u, ay + v)
        };
        canvas.blend(x.round() as i64, y.round() as i64, line.colour, cov);
    });
}

/// Label size for an image `height` pixels tall: 1/36 of the height, 12 to 28 px (13 px on
/// 480-row views, 20 px on 720-row views).
fn label_px(height: u32) -> f32 {
    (height as f32 / 36.0).clamp(12.0, 28.0)
}

/// Inclusive integer pixel corners `(x0, y0, x1, y1)`.
type PixelRect = (i64, i64, i64, i64);

/// A box in inclusive integer pixel corners, `None` when it is not drawable (non-finite or
/// negative size). Corners round to the nearest pixel edge; a box under a pixel wide is one
/// pixel wide.
fn pixel_rect(b: &BoxXywh) -> Option<PixelRect> {
    if ![b.x, b.y, b.w, b.h].iter().all(|v| v.is_finite()) || b.w < 0.0 || b.h < 0.0 {
        return None;
    }
    let r = |v: f64| v.round().clamp(-1e12, 1e12) as i64;
    let (x0, y0) = (r(b.x), r(b.y));
    let (x1, y1) = ((r(b.x + b.w) - 1).max(x0), (r(b.y + b.h) - 1).max(y0));
    Some((x0, y0, x1, y1))
}

/// Where a tag goes, in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tag {
    left: i64,
    top: i64,
    width: i64,
    height: i64,
}

/// Lays out the tag of a box with inclusive corners `rect`: just above the box, flush with
/// its left edge; inside the box's top when there is no room above; shifted left to stay in
/// the image when the box is at the right edge.
fn tag_layout(font: &FontRef<'_>, px: f32, img_w: u32, rect: PixelRect, text: &str) -> Tag {
    let (w, text_h) = text_size(font, px, text);
    let width = w.ceil() as i64 + 2 * TAG_PAD_X;
    let height = text_h.ceil() as i64 + 2 * TAG_PAD_Y;
    let (x0, y0, _, _) = rect;
    let top = if y0 - height >= 0 {
        y0 - height
    } else {
        y0.max(0)
    };
    let left = x0.min(img_w as i64 - width).max(0);
    Tag {
        left,
        top,
        width,
        height,
    }
}

struct Canvas<'a> {
    w: i64,
    h: i64,
    data: &'a mut [u8],
}

impl Canvas<'_> {
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if (0..self.w).contains(&x) && (0..self.h).contains(&y) {
            let i = ((y * self.w + x) * 3) as usize;
            self.data[i..i + 3].copy_from_slice(&c);
        }
    }
    /// Blends `c` over pixel `(x, y)` with opacity `a` in `[0, 1]` (glyph coverage).
    fn blend(&mut self, x: i64, y: i64, c: [u8; 3], a: f32) {
        if (0..self.w).contains(&x) && (0..self.h).contains(&y) {
            let a = a.clamp(0.0, 1.0);
            let i = ((y * self.w + x) * 3) as usize;
            for (px, &ck) in self.data[i..i + 3].iter_mut().zip(&c) {
                let old = *px as f32;
                *px = (old + (ck as f32 - old) * a).round() as u8;
            }
        }
    }
    /// Fills the inclusive rectangle, clipped to the image.
    fn fill(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 3]) {
        for y in y0.max(0)..=y1.min(self.h - 1) {
            for x in x0.max(0)..=x1.min(self.w - 1) {
                self.put(x, y, c);
            }
        }
    }
    /// A [`LINE_PX`] border inside the inclusive rectangle.
    fn border(&mut self, (x0, y0, x1, y1): PixelRect, c: [u8; 3]) {
        let t = LINE_PX - 1;
        self.fill(x0, y0, x1, (y0 + t).min(y1), c);
        self.fill(x0, (y1 - t).max(y0), x1, y1, c);
        self.fill(x0, y0, (x0 + t).min(x1), y1, c);
        self.fill((x1 - t).max(x0), y0, x1, y1, c);
    }
}

/// `rgb` with `boxes` drawn on it: a [`LINE_PX`] border inside each box in [`id_colour`],
/// and, when the label is not empty, a tag of that colour holding the label in black or
/// white (whichever contrasts). Borders are drawn first and tags last, so a tag is never
/// crossed by another box's border. Boxes partly outside the image are clipped; boxes with a
/// non-finite coordinate or a negative size are skipped. An `rgb` whose `data` does not hold
/// `width * height * 3` bytes is returned unchanged ([`write_overlay_png`] reports it).
pub fn draw_overlay(rgb: &RgbImage, boxes: &[OverlayBox]) -> RgbImage {
    let mut out = rgb.clone();
    if rgb.data.len() != rgb.width as usize * rgb.height as usize * 3 {
        return out;
    }
    let mut canvas = Canvas {
        w: rgb.width as i64,
        h: rgb.height as i64,
        data: &mut out.data,
    };
    let drawable: Vec<(&OverlayBox, PixelRect)> = boxes
        .iter()
        .filter_map(|b| pixel_rect(&b.bbox).map(|r| (b, r)))
        // Wholly outside the image: nothing to draw, and no tag pulled in from off-screen.
        .filter(|(_, (x0, y0, x1, y1))| *x1 >= 0 && *y1 >= 0 && *x0 < canvas.w && *y0 < canvas.h)
        .collect();
    for (b, rect) in &drawable {
        canvas.border(*rect, id_colour(b.id));
    }
    let Some(font) = font(true) else {
        return out; // the embedded font always parses; without it, boxes only
    };
    let px = label_px(rgb.height);
    for (b, rect) in &drawable {
        if b.label.is_empty() {
            continue;
        }
        let bg = id_colour(b.id);
        let fg = text_colour(bg);
        let tag = tag_layout(font, px, rgb.width, *rect, &b.label);
        let (right, bottom) = (tag.left + tag.width, tag.top + tag.height);
        canvas.fill(tag.left, tag.top, right - 1, bottom - 1, bg);
        let (ox, oy) = (tag.left + TAG_PAD_X, tag.top + TAG_PAD_Y);
        raster(font, px, &b.label, |u, v, cov| {
            let (x, y) = (ox + u, oy + v);
            // Keep glyph ink inside its tag (a descender must not eat the border).
            if (tag.left..right).contains(&x) && (tag.top..bottom).contains(&y) {
                canvas.blend(x, y, fg, cov);
            }
        });
    }
    out
}

/// Draws `boxes` on `rgb` ([`draw_overlay`]) and writes an RGB PNG to `path` atomically
/// (temp file + rename, missing folders created), through `motdetr_data::write_rgb_png`.
/// Errors when `rgb.data` is not `width * height * 3` bytes or the write fails.
pub fn write_overlay_png(
    path: &Path,
    rgb: &RgbImage,
    boxes: &[OverlayBox],
) -> Result<(), VizError> {
    let want = rgb.width as usize * rgb.height as usize * 3;
    if rgb.data.len() != want {
        return Err(VizError::Input {
            what: "overlay",
            path: path.to_path_buf(),
            message: format!(
                "RGB data has {} bytes, expected {} x {} x 3 = {want}",
                rgb.data.len(),
                rgb.width,
                rgb.height
            ),
        });
    }
    let img = draw_overlay(rgb, boxes);
    motdetr_data::write_rgb_png(path, &img).map_err(|source| VizError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(w: u32, h: u32) -> RgbImage {
        RgbImage::new(w, h, vec![90; (w * h * 3) as usize]).unwrap()
    }

    fn px(img: &RgbImage, x: i64, y: i64) -> [u8; 3] {
        let i = ((y * img.width as i64 + x) * 3) as usize;
        [img.data[i], img.data[i + 1], img.data[i + 2]]
    }

    fn bx(x: f64, y: f64, w: f64, h: f64, id: Option<i64>, label: &str) -> OverlayBox {
        OverlayBox {
            bbox: BoxXywh { x, y, w, h },
            id,
            label: label.into(),
        }
    }

    #[test]
    fn borders_change_exactly_the_border_pixels() {
        let img = grey(64, 48);
        let boxes = [
            bx(10.0, 8.0, 20.0, 15.0, Some(3), ""),
            bx(50.0, 40.0, 30.0, 30.0, None, ""),
        ];
        let out = draw_overlay(&img, &boxes);
        for y in 0..48i64 {
            for x in 0..64i64 {
                // Box 1: columns 10..=29, rows 8..=22; box 2 clipped at the image's corner.
                let in1 = (10..=29).contains(&x) && (8..=22).contains(&y);
                let inner1 = (12..=27).contains(&x) && (10..=20).contains(&y);
                let in2 = x >= 50 && y >= 40;
                let inner2 = x >= 52 && y >= 42;
                let want = if in1 && !inner1 {
                    id_colour(Some(3))
                } else if in2 && !inner2 {
                    [255, 255, 255]
                } else {
                    [90, 90, 90]
                };
                assert_eq!(px(&out, x, y), want, "pixel ({x}, {y})");
            }
        }
    }

    #[test]
    fn labels_draw_readable_text_only_in_their_tag() {
        let img = grey(200, 120);
        let b = bx(40.0, 50.0, 60.0, 40.0, Some(7), "7 0.93");
        let out = draw_overlay(&img, std::slice::from_ref(&b));
        let rect = pixel_rect(&b.bbox).unwrap();
        let tag = tag_layout(font(true).unwrap(), label_px(120), 200, rect, &b.label);
        assert_eq!(
            tag.top + tag.height,
            50,
            "the tag sits on the box's top edge"
        );
        let bg = id_colour(Some(7));
        let fg = text_colour(bg);
        let (mut text, mut fill) = (0, 0);
        for y in 0..120i64 {
            for x in 0..200i64 {
                let in_box = (rect.0..=rect.2).contains(&x) && (rect.1..=rect.3).contains(&y);
                let in_tag = (tag.left..tag.left + tag.width).contains(&x)
                    && (tag.top..tag.top + tag.height).contains(&y);
                let p = px(&out, x, y);
                if in_tag {
                    // Anti-aliased text: count pixels nearer the text colour than the tag's.
                    let d = |c: [u8; 3]| {
                        (0..3)
                            .map(|k| (p[k] as i32 - c[k] as i32).abs())
                            .sum::<i32>()
                    };
                    if p == bg {
                        fill += 1;
                    } else if d(fg) < d(bg) {
                        text += 1;
                    }
                } else if !in_box {
                    assert_eq!(p, [90, 90, 90], "pixel ({x}, {y}) outside box and tag");
                }
            }
        }
        assert!(text > 30, "only {text} solid text pixels");
        assert!(fill > text, "the tag is mostly background");
    }

    #[test]
    fn tags_stay_inside_the_image() {
        let img = grey(100, 60);
        // At the top edge: no room above, so the tag goes inside the box.
        let rect = pixel_rect(&BoxXywh {
            x: 80.0,
            y: 0.0,
            w: 20.0,
            h: 20.0,
        })
        .unwrap();
        let tag = tag_layout(font(true).unwrap(), label_px(60), 100, rect, "123 0.99");
        assert_eq!(tag.top, 0);
        assert!(tag.left >= 0 && tag.left + tag.width <= 100, "{tag:?}");
        let boxes = [bx(80.0, 0.0, 20.0, 20.0, Some(123), "123 0.99")];
        assert_ne!(draw_overlay(&img, &boxes), img);
    }

    #[test]
    fn bad_boxes_and_images_never_panic() {
        let img = grey(32, 32);
        let boxes = [
            bx(f64::NAN, 0.0, 5.0, 5.0, Some(1), "nan"),
            bx(0.0, 0.0, -5.0, 5.0, Some(1), "neg"),
            bx(1e300, -1e300, 1e300, 1e300, Some(i64::MIN), "huge"),
            bx(-50.0, -50.0, 10.0, 10.0, Some(i64::MAX), "off-screen"),
            bx(40.0, 40.0, 10.0, 10.0, Some(2), "off-screen"),
        ];
        assert_eq!(draw_overlay(&img, &boxes), img, "nothing drawable");
        let tiny = bx(3.2, 4.4, 0.1, 0.1, Some(5), "");
        let out = draw_overlay(&img, &[tiny]);
        assert_eq!(
            px(&out, 3, 4),
            id_colour(Some(5)),
            "a sub-pixel box is one pixel"
        );
        let bad = RgbImage {
            width: 4,
            height: 4,
            data: vec![0; 5],
        };
        assert_eq!(
            draw_overlay(&bad, &[bx(0.0, 0.0, 2.0, 2.0, None, "x")]),
            bad
        );
        let dir = tempfile::tempdir().unwrap();
        assert!(write_overlay_png(&dir.path().join("bad.png"), &bad, &[]).is_err());
    }

    #[test]
    fn id_colours_are_stable_and_distinct() {
        assert_eq!(id_colour(Some(7)), id_colour(Some(7)));
        let cs: Vec<[u8; 3]> = (0..8).map(|i| id_colour(Some(i))).collect();
        for i in 0..cs.len() {
            for j in i + 1..cs.len() {
                let d: i32 = (0..3)
                    .map(|k| (cs[i][k] as i32 - cs[j][k] as i32).abs())
                    .sum();
                assert!(d > 60, "ids {i} and {j}: {:?} vs {:?}", cs[i], cs[j]);
            }
        }
        assert_eq!(id_colour(None), [255, 255, 255]);
        let _ = id_colour(Some(-1));
    }

    #[test]
    fn overlay_png_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("o/overlay.png");
        let img = grey(80, 60);
        let boxes = [bx(10.0, 20.0, 30.0, 30.0, Some(4), "4")];
        write_overlay_png(&path, &img, &boxes).unwrap();
        let back = motdetr_data::read_rgb_png(&path).unwrap();
        assert_eq!(back, draw_overlay(&img, &boxes));
        assert!(!dir.path().join("o/overlay.png.tmp").exists());
    }
}
