//! PNG line plots: training-loss curves, the training summary (losses over
//! validation mAP) and HOTA against the localisation threshold alpha.
//!
//! Why these crates: `plotters` draws axes, ticks, grids and legends into an in-memory RGB
//! buffer (`bitmap_backend`, no encoder features), so nothing in it needs a system library.
//! Its default `ttf` feature would go through font-kit and fontconfig to find system fonts,
//! which a fresh machine or CI may not have; the `ab_glyph` feature instead rasterises a font
//! we register ourselves, and the `dejavu` crate embeds DejaVu Sans (Bitstream Vera licence,
//! free to embed and redistribute). Together they add about a dozen small crates and no build
//! script. The buffer is encoded by `motdetr_data::write_rgb_png` (image 0.25, already in the
//! workspace), which also makes the write atomic (temp file + rename): a plot rewritten after
//! every epoch is never seen half-written.
//!
//! Input policy, the same for every function here: a point with a non-finite x or y (a loss
//! that diverged to NaN, a metric not computed yet) is dropped and breaks its line, so the gap
//! is visible rather than bridged; a series with no finite point is left out (and out of the
//! legend); a plot with nothing at all to draw is an error, never a panic. Output is
//! deterministic: the same input gives byte-identical PNGs.

use crate::error::VizError;
use crate::overlay::{TextLine, draw_text, text_width};
use motdetr_data::RgbImage;
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

type Result<T> = std::result::Result<T, VizError>;

fn input_err(what: &'static str, path: &Path, message: impl Into<String>) -> VizError {
    VizError::Input {
        what,
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Size of [`loss_curves_png`] and [`hota_alpha_png`] images, in pixels.
pub const PLOT_SIZE: (u32, u32) = (1000, 600);
/// Size of [`training_png`] images (two panels stacked), in pixels.
pub const TRAINING_SIZE: (u32, u32) = (1000, 900);

/// Tableau 10: distinguishable, colour-blind-friendlier than plotters' primaries, and fixed
/// so that series `i` has the same colour in every plot of a run.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of series `i` (the palette repeats after 10 series).
pub fn series_colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

const FONT: &str = "sans-serif";
const CAPTION_PX: u32 = 26;
const AXIS_DESC_PX: u32 = 19;
const TICK_PX: u32 = 16;
const LEGEND_PX: u32 = 17;
const LINE_PX: u32 = 2;

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once per process).
/// plotters' `ab_glyph` font table is global; without a registered font every text
/// element fails with `FontUnavailable`.
fn ensure_fonts() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok { Ok(()) } else { Err(VizError::Font) }
}

/// One series after the input policy: its finite runs of points.
struct Clean {
    name: String,
    colour: RGBColor,
    segments: Vec<Vec<(f64, f64)>>,
}

/// Splits `points` at non-finite points; `None` when no point is finite.
fn segments(points: &[(f64, f64)]) -> Option<Vec<Vec<(f64, f64)>>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            out.last_mut().expect("never empty").push((x, y));
        } else if !out.last().expect("never empty").is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    (!out.is_empty()).then_some(out)
}

/// Applies the input policy; colours follow the *input* index so a series keeps its colour
/// when an earlier one is dropped for having no finite point.
fn clean(series: &[(String, Vec<(f64, f64)>)]) -> Vec<Clean> {
    series
        .iter()
        .enumerate()
        .filter_map(|(i, (name, pts))| {
            segments(pts).map(|segments| Clean {
                name: name.clone(),
                colour: series_colour(i),
                segments,
            })
        })
        .collect()
}

fn points(series: &[Clean]) -> impl Iterator<Item = (f64, f64)> + '_ {
    series
        .iter()
        .flat_map(|s| s.segments.iter().flatten().copied())
}

/// `[min, max]` of `values`, or `None` for no value.
fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// The x range: the data's extent, widened when it is a single value (plotters needs a
/// non-empty range).
fn x_range(lo: f64, hi: f64) -> Range<f64> {
    if hi > lo {
        lo..hi
    } else {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        lo - pad..hi + pad
    }
}

/// [`x_range`] widened by 1.5 % on each side, so that markers on the first and last x are
/// drawn whole rather than cut in half by the axis.
fn x_range_for_markers(lo: f64, hi: f64) -> Range<f64> {
    let r = x_range(lo, hi);
    let pad = 0.015 * (r.end - r.start);
    r.start - pad..r.end + pad
}

/// A linear y range with 5 % headroom; it starts at 0 when the data is non-negative (a loss
/// or a score read against zero), and is widened when the data is a single value.
fn linear_y_range(lo: f64, hi: f64) -> Range<f64> {
    let lo = if lo >= 0.0 { 0.0 } else { lo };
    let span = hi - lo;
    if span > 0.0 {
        lo - if lo < 0.0 { 0.05 * span } else { 0.0 }..hi + 0.05 * span
    } else {
        let pad = if hi == 0.0 { 1.0 } else { hi.abs() * 0.1 };
        lo - pad..hi + pad
    }
}

/// The y range of a score: `[0, 1]` when every value is at most 1 (TrackEval and pycocotools
/// fractions), else `[0, 100]` (percentages), widened if a value lies outside it. A fixed
/// range makes plots of different runs comparable by eye.
fn score_y_range(lo: f64, hi: f64) -> Range<f64> {
    let top = if hi <= 1.0 { 1.0 } else { hi.max(100.0) };
    lo.min(0.0)..top * 1.02
}

/// Tick labels: at most 4 significant digits, no trailing zeros, scientific notation for
/// very small or large values (the log-scale loss axis goes down to 1e-3 and below).
fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        s.replace(".0e", "e")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" { "0".into() } else { s.into() }
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Renders `draw` on a white `width x height` canvas, then the text it returns (see
/// `crate::overlay::draw_text` for why plotters draws only the tick labels), and writes
/// the result as an RGB PNG atomically.
fn render_png(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> Result<Vec<TextLine>>,
) -> Result<()> {
    ensure_fonts()?;
    let mut buf = vec![0u8; width as usize * height as usize * 3];
    let text = {
        let backend = BitMapBackend::with_buffer_and_format(&mut buf, (width, height))
            .map_err(|e| VizError::Draw(format!("plot canvas: {e}")))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let text = draw(&root)?;
        root.present().map_err(draw_err)?;
        text
    };
    for line in &text {
        draw_text(&mut buf, width, height, line);
    }
    let img = RgbImage::new(width, height, buf).map_err(VizError::Draw)?;
    motdetr_data::write_rgb_png(path, &img).map_err(|source| VizError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn draw_err(e: impl std::fmt::Display) -> VizError {
    VizError::Draw(e.to_string())
}

/// Labels of one panel.
struct Panel<'s> {
    caption: &'s str,
    x_label: &'s str,
    y_label: &'s str,
    /// Draw a marker at every point (for sparse curves: per-epoch mAP, 19 alphas).
    markers: bool,
    /// Text shown in the middle when there is no series (a panel that has no data yet).
    empty_note: &'s str,
}

const BLACK_RGB: [u8; 3] = [0, 0, 0];

fn text(text: &str, px: u32, at: (i32, i32)) -> TextLine {
    TextLine {
        text: text.to_string(),
        px: px as f32,
        colour: BLACK_RGB,
        bold: false,
        at: (at.0 as f64, at.1 as f64),
        left_aligned: false,
        vertical: false,
    }
}

/// Space above the plotting area for the caption, and the margin on the other sides.
const TOP_PX: u32 = 52;
const MARGIN_PX: u32 = 16;
/// Room below / left of the plotting area for tick labels and the axis name (sized for the
/// widest tick labels, "0.125" and "1e-3", at TICK_PX, plus the name at AXIS_DESC_PX).
const X_AREA_PX: u32 = 56;
const Y_AREA_PX: u32 = 82;

/// Draws one chart: mesh and tick labels (plotters), one line per segment, markers, and a
/// legend in the top-right corner when there is more than one series. Returns the caption,
/// axis names, legend labels and note, in canvas pixels, for [`render_png`] to draw.
/// Generic over the y axis so the same code draws linear and log scales.
fn draw_panel<Y>(
    area: &Area<'_>,
    panel: &Panel<'_>,
    x: Range<f64>,
    y: Y,
    series: &[Clean],
) -> Result<Vec<TextLine>>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN_PX)
        .margin_top(TOP_PX)
        // Half the last x tick label ("20", "0.95") hangs past the plotting area.
        .margin_right(2 * MARGIN_PX)
        .x_label_area_size(X_AREA_PX)
        .y_label_area_size(Y_AREA_PX)
        .build_cartesian_2d(x, y)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .label_style((FONT, TICK_PX))
        .x_label_formatter(&|v: &f64| fmt_tick(*v))
        .y_label_formatter(&|v: &f64| fmt_tick(*v))
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(BLACK.mix(0.04))
        .draw()
        .map_err(draw_err)?;

    for s in series {
        let style = s.colour.stroke_width(LINE_PX);
        for seg in &s.segments {
            chart
                .draw_series(LineSeries::new(seg.iter().copied(), style))
                .map_err(draw_err)?;
            // A lone point draws no line: always mark it, or it would vanish.
            if panel.markers || seg.len() == 1 {
                chart
                    .draw_series(seg.iter().map(|&p| Circle::new(p, 3, s.colour.filled())))
                    .map_err(draw_err)?;
            }
        }
    }

    // Canvas pixels of the area and of the plotting area inside it.
    let (ax, ay) = area.get_base_pixel();
    let (aw, _) = area.dim_in_pixel();
    let (px0, py0) = chart.plotting_area().get_base_pixel();
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let (pw, ph) = (pw as i32, ph as i32);
    let mut lines = vec![
        text(
            panel.caption,
            CAPTION_PX,
            (ax + aw as i32 / 2, ay + TOP_PX as i32 / 2),
        ),
        text(
            panel.x_label,
            AXIS_DESC_PX,
            (px0 + pw / 2, py0 + ph + X_AREA_PX as i32 - 14),
        ),
        TextLine {
            vertical: true,
            ..text(
                panel.y_label,
                AXIS_DESC_PX,
                (px0 - Y_AREA_PX as i32 + 12, py0 + ph / 2),
            )
        },
    ];
    if series.is_empty() && !panel.empty_note.is_empty() {
        lines.push(TextLine {
            colour: [100, 100, 100],
            ..text(panel.empty_note, AXIS_DESC_PX, (px0 + pw / 2, py0 + ph / 2))
        });
    }
    if series.len() > 1 {
        lines.extend(draw_legend(area, (px0 + pw, py0), series)?);
    }
    Ok(lines)
}

/// The legend box, inset in the top-right corner `(right, top)` (canvas pixels) of the
/// plotting area: a line sample per series in its colour, then its name.
fn draw_legend(
    area: &Area<'_>,
    (right, top): (i32, i32),
    series: &[Clean],
) -> Result<Vec<TextLine>> {
    const ROW: i32 = 24;
    const SAMPLE: i32 = 26;
    const PAD: i32 = 10;
    let widest = series
        .iter()
        .map(|s| text_width(&s.name, LEGEND_PX as f32))
        .fold(0.0f32, f32::max)
        .ceil() as i32;
    let w = PAD + SAMPLE + 8 + widest + PAD;
    let h = PAD + ROW * series.len() as i32 + PAD - 6;
    // Area-local pixels for plotters; canvas pixels for the returned text.
    let (ax, ay) = area.get_base_pixel();
    let (x1, y0) = (right - 12, top + 12);
    let x0 = x1 - w;
    let local = |x: i32, y: i32| (x - ax, y - ay);
    area.draw(&Rectangle::new(
        [local(x0, y0), local(x1, y0 + h)],
        WHITE.mix(0.9).filled(),
    ))
    .map_err(draw_err)?;
    area.draw(&Rectangle::new(
        [local(x0, y0), local(x1, y0 + h)],
        BLACK.mix(0.4),
    ))
    .map_err(draw_err)?;
    let mut lines = Vec::with_capacity(series.len());
    for (i, s) in series.iter().enumerate() {
        let cy = y0 + PAD + ROW * i as i32 + ROW / 2 - 3;
        area.draw(&PathElement::new(
            vec![local(x0 + PAD, cy), local(x0 + PAD + SAMPLE, cy)],
            s.colour.stroke_width(3),
        ))
        .map_err(draw_err)?;
        lines.push(TextLine {
            left_aligned: true,
            ..text(&s.name, LEGEND_PX, (x0 + PAD + SAMPLE + 8, cy))
        });
    }
    Ok(lines)
}

/// Draws a loss panel: log y when every plotted value is > 0 (losses span decades and the
/// late-training detail is what one looks for), linear otherwise (log of 0 is undefined).
fn draw_loss_panel(
    area: &Area<'_>,
    panel: &Panel<'_>,
    x: Range<f64>,
    series: &[Clean],
) -> Result<Vec<TextLine>> {
    let (lo, hi) = extent(points(series).map(|p| p.1)).unwrap_or((0.0, 1.0));
    if lo > 0.0 {
        let (lo, hi) = if hi / lo > 1.5 {
            (lo / 1.25, hi * 1.25)
        } else {
            (lo * 0.9, hi * 1.1)
        };
        let y: LogCoord<f64> = (lo..hi).log_scale().into();
        draw_panel(area, panel, x, y, series)
    } else {
        let y: RangedCoordf64 = linear_y_range(lo, hi).into();
        draw_panel(area, panel, x, y, series)
    }
}

/// Line plot of several training-loss series (e.g. total, det, ce, l1, giou, id), one colour
/// and one legend entry each, to `path` as a [`PLOT_SIZE`] PNG.
///
/// `series` holds `(name, points)` with points `(x, loss)`, x in the unit named by `x_label`
/// ("epoch", "step"). The y axis is logarithmic when every finite loss is > 0, else linear.
/// Non-finite points are dropped and break the line; a series with no finite point is left
/// out; no finite point at all is an error (see the module docs).
pub fn loss_curves_png(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    let series = clean(series);
    let Some((x0, x1)) = extent(points(&series).map(|p| p.0)) else {
        return Err(input_err("loss plot", path, "no finite point to plot"));
    };
    let panel = Panel {
        caption: title,
        x_label,
        y_label: "loss",
        markers: false,
        empty_note: "",
    };
    render_png(path, PLOT_SIZE, |root| {
        draw_loss_panel(root, &panel, x_range(x0, x1), &series)
    })
}

/// The training summary, two panels on one [`TRAINING_SIZE`] PNG: on top the loss series as
/// in [`loss_curves_png`], below the validation mAP@0.5 per epoch (`(epoch, mAP)`, mAP as a
/// fraction or a percentage, see the axis rule below).
///
/// Both panels share one x axis in epochs (fractional epochs for per-step losses), so the
/// mAP point of epoch `e` sits under the losses of epoch `e`. Losses with no finite point are
/// an error; an empty (or all non-finite) `val_map` draws the lower panel with a "no
/// validation result yet" note, because the plot is written before the first validation.
/// The mAP axis is `[0, 1]`, or `[0, 100]` when a value exceeds 1.
pub fn training_png(
    path: &Path,
    losses: &[(String, Vec<(f64, f64)>)],
    val_map: &[(f64, f64)],
) -> Result<()> {
    let losses = clean(losses);
    let map: Vec<Clean> = segments(val_map)
        .map(|segments| Clean {
            name: "mAP@0.5".into(),
            colour: series_colour(0),
            segments,
        })
        .into_iter()
        .collect();
    let Some((x0, x1)) = extent(points(&losses).chain(points(&map)).map(|p| p.0)) else {
        return Err(input_err("training plot", path, "no finite loss to plot"));
    };
    if losses.is_empty() {
        return Err(input_err("training plot", path, "no finite loss to plot"));
    }
    let x = x_range_for_markers(x0, x1);
    let (my0, my1) = extent(points(&map).map(|p| p.1)).unwrap_or((0.0, 1.0));
    render_png(path, TRAINING_SIZE, |root| {
        let (top, bottom) = root.split_vertically(TRAINING_SIZE.1 * 3 / 5);
        let top_panel = Panel {
            caption: "Training losses",
            x_label: "epoch",
            y_label: "loss",
            markers: false,
            empty_note: "",
        };
        let mut lines = draw_loss_panel(&top, &top_panel, x.clone(), &losses)?;
        let bottom_panel = Panel {
            caption: "Validation mAP@0.5",
            x_label: "epoch",
            y_label: "mAP@0.5",
            markers: true,
            empty_note: "no validation result yet",
        };
        let y: RangedCoordf64 = score_y_range(my0, my1).into();
        lines.extend(draw_panel(&bottom, &bottom_panel, x, y, &map)?);
        Ok(lines)
    })
}

/// HOTA against the localisation threshold alpha, one line (with markers) per method and a
/// legend, to `path` as a [`PLOT_SIZE`] PNG.
///
/// `curves` holds `(method, alphas, hota)`; `alphas[i]` pairs with `hota[i]` (TrackEval's
/// 19 alphas 0.05..0.95 and its `HOTA` array). Different lengths are an error; non-finite
/// pairs are dropped and a method with none left is left out; nothing left at all is an
/// error. The y axis is `[0, 1]`, or `[0, 100]` when a value exceeds 1 (percentages).
pub fn hota_alpha_png(
    path: &Path,
    title: &str,
    curves: &[(String, Vec<f64>, Vec<f64>)],
) -> Result<()> {
    let mut series = Vec::with_capacity(curves.len());
    for (name, alphas, hota) in curves {
        if alphas.len() != hota.len() {
            return Err(input_err(
                "HOTA plot",
                path,
                format!(
                    "method {name:?} has {} alphas but {} HOTA values",
                    alphas.len(),
                    hota.len()
                ),
            ));
        }
        let pts: Vec<(f64, f64)> = alphas.iter().copied().zip(hota.iter().copied()).collect();
        series.push((name.clone(), pts));
    }
    let series = clean(&series);
    let (Some((x0, x1)), Some((y0, y1))) = (
        extent(points(&series).map(|p| p.0)),
        extent(points(&series).map(|p| p.1)),
    ) else {
        return Err(input_err("HOTA plot", path, "no finite point to plot"));
    };
    let panel = Panel {
        caption: title,
        x_label: "localisation threshold α",
        y_label: "HOTA",
        markers: true,
        empty_note: "",
    };
    render_png(path, PLOT_SIZE, |root| {
        let y: RangedCoordf64 = score_y_range(y0, y1).into();
        draw_panel(root, &panel, x_range_for_markers(x0, x1), y, &series)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use motdetr_data::read_rgb_png;

    fn loss_series() -> Vec<(String, Vec<(f64, f64)>)> {
        let names = ["total", "det", "ce", "l1", "giou", "id"];
        names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let pts = (0..200)
                    .map(|i| {
                        let e = i as f64 / 10.0;
                        (
                            e,
                            (3.0 - k as f64 * 0.4) * (-e / 6.0).exp() + 0.02 * (k + 1) as f64,
                        )
                    })
                    .collect();
                (n.to_string(), pts)
            })
            .collect()
    }

    fn count_colour(img: &RgbImage, c: RGBColor, tol: i32) -> usize {
        img.data
            .chunks_exact(3)
            .filter(|p| {
                (p[0] as i32 - c.0 as i32).abs() <= tol
                    && (p[1] as i32 - c.1 as i32).abs() <= tol
                    && (p[2] as i32 - c.2 as i32).abs() <= tol
            })
            .count()
    }

    fn count_dark(img: &RgbImage) -> usize {
        img.data
            .chunks_exact(3)
            .filter(|p| p.iter().all(|&v| v < 80))
            .count()
    }

    #[test]
    fn loss_plot_is_written_decodable_sized_and_has_every_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/loss.png");
        let series = loss_series();
        loss_curves_png(&path, "Losses", "epoch", &series).unwrap();
        let img = read_rgb_png(&path).unwrap();
        assert_eq!((img.width, img.height), PLOT_SIZE);
        assert!(!dir.path().join("sub/loss.png.tmp").exists());
        for i in 0..series.len() {
            let n = count_colour(&img, series_colour(i), 10);
            assert!(n > 300, "series {i}: only {n} pixels of its colour");
        }
        // Text (title, ticks, labels) and axes are drawn in black.
        assert!(count_dark(&img) > 2000, "no text or axes");
    }

    #[test]
    fn plots_are_deterministic() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
        loss_curves_png(&a, "Losses", "epoch", &loss_series()).unwrap();
        loss_curves_png(&b, "Losses", "epoch", &loss_series()).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }

    #[test]
    fn nan_points_are_dropped_and_empty_input_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.png");
        let series = vec![
            (
                "ok".to_string(),
                vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 0.5), (3.0, 0.4)],
            ),
            (
                "all-nan".to_string(),
                vec![(f64::NAN, 1.0), (1.0, f64::INFINITY)],
            ),
            ("empty".to_string(), vec![]),
            (
                "zero-and-negative".to_string(),
                vec![(0.0, 0.0), (3.0, -0.2)],
            ),
        ];
        loss_curves_png(&path, "with NaN", "step", &series).unwrap();
        let img = read_rgb_png(&path).unwrap();
        assert!(count_colour(&img, series_colour(0), 10) > 100);
        assert!(count_colour(&img, series_colour(3), 10) > 100);

        let err = loss_curves_png(&path, "t", "x", &[]).unwrap_err();
        assert!(err.to_string().contains("no finite point"), "{err}");
        let all_nan = vec![("n".to_string(), vec![(f64::NAN, f64::NAN)])];
        assert!(loss_curves_png(&path, "t", "x", &all_nan).is_err());
        assert!(training_png(&path, &all_nan, &[(1.0, 0.5)]).is_err());
        assert!(hota_alpha_png(&path, "t", &[]).is_err());
        let mismatched = vec![("m".to_string(), vec![0.05, 0.1], vec![0.5])];
        let err = hota_alpha_png(&path, "t", &mismatched).unwrap_err();
        assert!(err.to_string().contains("2 alphas but 1"), "{err}");
    }

    #[test]
    fn single_points_and_flat_series_still_draw() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("one.png");
        let series = vec![("one".to_string(), vec![(5.0, 2.0)])];
        loss_curves_png(&path, "one point", "epoch", &series).unwrap();
        let img = read_rgb_png(&path).unwrap();
        assert!(
            count_colour(&img, series_colour(0), 10) > 10,
            "the lone point is marked"
        );
        let flat = vec![("flat".to_string(), vec![(0.0, 0.0), (1.0, 0.0)])];
        loss_curves_png(&path, "flat", "epoch", &flat).unwrap();
    }

    #[test]
    fn training_plot_has_two_panels() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train.png");
        let map: Vec<(f64, f64)> = (1..=20)
            .map(|e| (e as f64, 0.9 - 0.8 * (-(e as f64) / 5.0).exp()))
            .collect();
        training_png(&path, &loss_series(), &map).unwrap();
        let img = read_rgb_png(&path).unwrap();
        assert_eq!((img.width, img.height), TRAINING_SIZE);
        // The mAP line (series colour 0) appears in the lower panel.
        let split = TRAINING_SIZE.1 * 3 / 5;
        let lower = RgbImage::new(
            img.width,
            img.height - split,
            img.data[(split * img.width * 3) as usize..].to_vec(),
        )
        .unwrap();
        assert!(count_colour(&lower, series_colour(0), 10) > 300);
        // Before the first validation the lower panel is drawn with a note.
        training_png(&path, &loss_series(), &[]).unwrap();
        assert!(read_rgb_png(&path).is_ok());
    }

    #[test]
    fn hota_plot_draws_every_method() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hota.png");
        let alphas: Vec<f64> = (1..=19).map(|i| i as f64 * 0.05).collect();
        let curves: Vec<(String, Vec<f64>, Vec<f64>)> = ["MOT-DETR", "hybrid", "SORT"]
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let h = alphas
                    .iter()
                    .map(|a| (0.85 - 0.1 * k as f64) * (1.0 - a * a))
                    .collect();
                (n.to_string(), alphas.clone(), h)
            })
            .collect();
        hota_alpha_png(&path, "HOTA vs alpha", &curves).unwrap();
        let img = read_rgb_png(&path).unwrap();
        assert_eq!((img.width, img.height), PLOT_SIZE);
        for k in 0..3 {
            assert!(count_colour(&img, series_colour(k), 10) > 300, "method {k}");
        }
    }

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(fmt_tick(0.0), "0");
        assert_eq!(fmt_tick(0.30000000000000004), "0.3");
        assert_eq!(fmt_tick(12.0), "12");
        assert_eq!(fmt_tick(0.125), "0.125");
        assert_eq!(fmt_tick(0.0001), "1e-4");
        assert_eq!(fmt_tick(-0.00001), "-1e-5");
        assert_eq!(fmt_tick(250000.0), "2.5e5");
    }
}
