//! Organised point clouds as PCD files (PCL's format, v0.7), as the authors store them.
//!
//! # What we write
//! ```text
//! # .PCD v0.7 - Point Cloud Data file format
//! VERSION 0.7
//! FIELDS x y z rgb
//! SIZE 4 4 4 4
//! TYPE F F F F
//! COUNT 1 1 1 1
//! WIDTH 960
//! HEIGHT 540
//! VIEWPOINT tx ty tz qw qx qy qz
//! POINTS 518400
//! DATA binary
//! ```
//! * `x y z`: f32 metres in the **camera** frame (OpenCV axes); NaN = no return (PCL's
//!   organised-cloud convention).
//! * `rgb`: PCL's packing, the u32 `(r << 16) | (g << 8) | b` stored as the f32 with the
//!   same bits (`TYPE F`, as PCL's `PointXYZRGB` does). The alpha byte is written 0: with
//!   alpha 255 every colour would be a NaN float, which text tools mangle.
//! * `VIEWPOINT`: the camera pose camera -> world (`CameraPose::to_viewpoint`).
//! * `DATA binary` (little-endian, points interleaved) or `DATA ascii` (one point per line,
//!   `nan` for NaN, `rgb` as the float's shortest exact decimal, as Open3D reads it).
//! * Layout [`PcdLayout::Standard`]: `WIDTH` = image columns, `HEIGHT` = image rows, points in
//!   image row-major order, so PCL's `cloud.at(col, row)` is the pixel `(col, row)`.
//!
//! # What we read
//! `DATA ascii`, `binary` and `binary_compressed` (PCL's LZF); any extra fields (skipped);
//! `x y z` as `F 4` or `F 8`; colour from `rgb` or `rgba` as `F 4`, `U 4` or `I 4`. In
//! ASCII, an `rgb` token written as a plain integer (what PCL >= 1.10 writes) is the packed
//! u32 itself; any other token is a float whose bits are the packed colour (Open3D's reading).
//!
//! # Row/column conventions
//! The authors' files put the number of image **rows** in `WIDTH`. Which order the points
//! are then in cannot be told from the header, so three layouts exist ([`PcdLayout`]) and a
//! reader picks one with [`LayoutHint`]: explicitly, or `Auto` from the known image size —
//! `WIDTH x HEIGHT == image width x height` is `Standard`; swapped dimensions are one of the
//! two swapped layouts, told apart by the data: the image-column stride is the one whose
//! neighbouring points lie closer together in 3D (median distance over valid pairs). A
//! square image, or a cloud without valid neighbour pairs, falls back to `Transposed` (the
//! reading that trusts the header).

use crate::atomic::{read_bytes, write_atomic_with};
use crate::error::{DataError, Result};
use crate::view::RgbImage;
use motdetr_geometry::{NO_RETURN, OrganisedCloud, is_valid_point};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// `DATA ascii` or `DATA binary`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PcdEncoding {
    Ascii,
    #[default]
    Binary,
}

/// How an organised PCD's `WIDTH`, `HEIGHT` and point order map to image pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PcdLayout {
    /// `WIDTH` = image columns, `HEIGHT` = image rows, point `row * WIDTH + col` (PCL's own).
    #[default]
    Standard,
    /// `WIDTH` = image rows, `HEIGHT` = image columns, and the header is honest: PCD point
    /// `i = col * image_height + row` (the image stored column-major).
    Transposed,
    /// `WIDTH` = image rows, `HEIGHT` = image columns, but the points are in image
    /// row-major order, `i = row * image_width + col` (only the header is swapped).
    RowsInWidthRowMajor,
}

/// How a reader decides the layout of a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayoutHint {
    /// Use this layout.
    Explicit(PcdLayout),
    /// Detect from the known image size (see the module docs).
    Auto { image_width: u32, image_height: u32 },
}

impl Default for LayoutHint {
    fn default() -> Self {
        LayoutHint::Explicit(PcdLayout::Standard)
    }
}

/// A PCD file read into image orientation.
#[derive(Debug, Clone, PartialEq)]
pub struct PcdCloud {
    /// `image_height x image_width` points, image row-major, as stored (camera frame for
    /// our files).
    pub cloud: OrganisedCloud,
    /// Colours in the same pixel order, when the file has a readable `rgb`/`rgba` field.
    pub rgb: Option<RgbImage>,
    /// Why `rgb` is `None` although the file has a colour field: an ASCII float colour
    /// written as `nan` (PCL's colours with alpha 255 and red >= 128 are NaN floats, whose
    /// bits the text lost), naming the first such data line.
    pub rgb_unreadable: Option<String>,
    /// `VIEWPOINT tx ty tz qw qx qy qz` (identity `0 0 0 1 0 0 0` when absent).
    pub viewpoint: [f64; 7],
    /// The layout that was used to read the file.
    pub layout: PcdLayout,
}

/// Packs a colour as PCL does: `(r << 16) | (g << 8) | b` (alpha 0) reinterpreted as f32.
pub fn pack_rgb([r, g, b]: [u8; 3]) -> f32 {
    f32::from_bits(((r as u32) << 16) | ((g as u32) << 8) | b as u32)
}

/// The inverse of [`pack_rgb`] (the alpha byte is ignored).
pub fn unpack_rgb(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

/// Writes an organised cloud (image row-major, `cloud.height() x cloud.width()`), with
/// optional colours of the same size, atomically.
pub fn write_pcd(
    path: &Path,
    cloud: &OrganisedCloud,
    rgb: Option<&RgbImage>,
    viewpoint: [f64; 7],
    encoding: PcdEncoding,
    layout: PcdLayout,
) -> Result<()> {
    let (w, h) = (cloud.width(), cloud.height());
    if let Some(c) = rgb
        && (c.width as usize != w || c.height as usize != h)
    {
        return Err(DataError::invalid(
            path,
            "rgb",
            format!(
                "colour image {}x{} does not match the cloud {w}x{h}",
                c.width, c.height
            ),
        ));
    }
    if viewpoint.iter().any(|v| !v.is_finite()) {
        return Err(DataError::invalid(path, "VIEWPOINT", "non-finite value"));
    }
    // PCD point order -> image pixel index.
    let (pcd_w, pcd_h) = match layout {
        PcdLayout::Standard => (w, h),
        PcdLayout::Transposed | PcdLayout::RowsInWidthRowMajor => (h, w),
    };
    let pixel_of = |i: usize| -> usize {
        match layout {
            PcdLayout::Standard | PcdLayout::RowsInWidthRowMajor => i,
            // i = col * h + row
            PcdLayout::Transposed => (i % h) * w + i / h,
        }
    };
    let fields = if rgb.is_some() { "x y z rgb" } else { "x y z" };
    let (size, ty, count) = if rgb.is_some() {
        ("4 4 4 4", "F F F F", "1 1 1 1")
    } else {
        ("4 4 4", "F F F", "1 1 1")
    };
    let vp = viewpoint.map(|v| v.to_string()).join(" ");
    let data = match encoding {
        PcdEncoding::Ascii => "ascii",
        PcdEncoding::Binary => "binary",
    };
    let header = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\n\
         TYPE {ty}\nCOUNT {count}\nWIDTH {pcd_w}\nHEIGHT {pcd_h}\nVIEWPOINT {vp}\nPOINTS {}\nDATA {data}\n",
        w * h
    );
    let pts = cloud.points();
    write_atomic_with(path, |f| {
        f.write_all(header.as_bytes())?;
        for i in 0..w * h {
            let k = pixel_of(i);
            let p = pts[k];
            let colour =
                rgb.map(|c| pack_rgb([c.data[3 * k], c.data[3 * k + 1], c.data[3 * k + 2]]));
            match encoding {
                PcdEncoding::Binary => {
                    for v in p {
                        f.write_all(&v.to_le_bytes())?;
                    }
                    if let Some(c) = colour {
                        f.write_all(&c.to_le_bytes())?;
                    }
                }
                PcdEncoding::Ascii => {
                    let t = |v: f32| {
                        if v.is_nan() {
                            "nan".to_string()
                        } else {
                            v.to_string()
                        }
                    };
                    write!(f, "{} {} {}", t(p[0]), t(p[1]), t(p[2]))?;
                    if let Some(c) = colour {
                        // Shortest exact decimal of the packed float (denormals included).
                        write!(f, " {:e}", c)?;
                    }
                    f.write_all(b"\n")?;
                }
            }
        }
        Ok(())
    })
}

/// Reads a PCD file (see the module docs for what is accepted).
pub fn read_pcd(path: &Path, hint: LayoutHint) -> Result<PcdCloud> {
    let bytes = read_bytes(path)?;
    parse_pcd(&bytes, path, hint)
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    ty: char,
    count: usize,
}

#[derive(Debug)]
struct Header {
    fields: Vec<Field>,
    width: usize,
    height: usize,
    points: usize,
    viewpoint: [f64; 7],
    data: String,
}

/// Splits the header off; returns it and the byte offset of the data.
fn parse_header(bytes: &[u8], path: &Path) -> Result<(Header, usize)> {
    let mut pos = 0;
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<char>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points) = (None, None, None);
    let mut viewpoint = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let mut line_no = 0;
    loop {
        if pos >= bytes.len() {
            return Err(DataError::pcd(
                path,
                "DATA",
                "header ends without a DATA line",
            ));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| {
                DataError::pcd(path, "header", format!("line {} is not text", line_no + 1))
            })?
            .trim();
        line_no += 1;
        pos = (end + 1).min(bytes.len());
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let key = it.next().unwrap_or_default().to_ascii_uppercase();
        let rest: Vec<&str> = it.collect();
        let nums = |what: &str| -> Result<Vec<usize>> {
            rest.iter()
                .map(|t| {
                    t.parse::<usize>().map_err(|_| {
                        DataError::pcd(path, what, format!("line {line_no}: `{t}` is not a count"))
                    })
                })
                .collect()
        };
        match key.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => names = Some(rest.iter().map(|s| s.to_string()).collect()),
            "SIZE" => sizes = Some(nums("SIZE")?),
            "COUNT" => counts = Some(nums("COUNT")?),
            "TYPE" => {
                let mut v = Vec::new();
                for t in &rest {
                    let c = t.chars().next().unwrap_or('?').to_ascii_uppercase();
                    if t.len() != 1 || !matches!(c, 'F' | 'U' | 'I') {
                        return Err(DataError::pcd(
                            path,
                            "TYPE",
                            format!("line {line_no}: unknown type `{t}`"),
                        ));
                    }
                    v.push(c);
                }
                types = Some(v);
            }
            "WIDTH" => width = Some(single(&nums("WIDTH")?, path, "WIDTH")?),
            "HEIGHT" => height = Some(single(&nums("HEIGHT")?, path, "HEIGHT")?),
            "POINTS" => points = Some(single(&nums("POINTS")?, path, "POINTS")?),
            "VIEWPOINT" => {
                if rest.len() != 7 {
                    return Err(DataError::pcd(
                        path,
                        "VIEWPOINT",
                        format!("line {line_no}: expected 7 numbers, got {}", rest.len()),
                    ));
                }
                for (k, t) in rest.iter().enumerate() {
                    viewpoint[k] =
                        t.parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite())
                            .ok_or_else(|| {
                                DataError::pcd(
                                    path,
                                    "VIEWPOINT",
                                    format!("line {line_no}: `{t}` is not a finite number"),
                                )
                            })?;
                }
            }
            "DATA" => {
                let data = rest
                    .first()
                    .map(|s| s.to_ascii_lowercase())
                    .unwrap_or_default();
                let names = names.ok_or_else(|| DataError::pcd(path, "FIELDS", "missing"))?;
                let sizes = sizes.ok_or_else(|| DataError::pcd(path, "SIZE", "missing"))?;
                let types = types.ok_or_else(|| DataError::pcd(path, "TYPE", "missing"))?;
                let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
                for (what, n) in [
                    ("SIZE", sizes.len()),
                    ("TYPE", types.len()),
                    ("COUNT", counts.len()),
                ] {
                    if n != names.len() {
                        return Err(DataError::pcd(
                            path,
                            what,
                            format!("{n} entries for {} fields", names.len()),
                        ));
                    }
                }
                let width = width.ok_or_else(|| DataError::pcd(path, "WIDTH", "missing"))?;
                let height = height.unwrap_or(1);
                let cells = width.checked_mul(height).ok_or_else(|| {
                    DataError::pcd(
                        path,
                        "WIDTH",
                        format!("WIDTH x HEIGHT = {width} x {height} overflows"),
                    )
                })?;
                let points = points.unwrap_or(cells);
                if points != cells {
                    return Err(DataError::pcd(
                        path,
                        "POINTS",
                        format!("{points} != WIDTH x HEIGHT = {width} x {height}"),
                    ));
                }
                let fields = names
                    .into_iter()
                    .zip(sizes)
                    .zip(types)
                    .zip(counts)
                    .map(|(((name, size), ty), count)| Field {
                        name,
                        size,
                        ty,
                        count,
                    })
                    .collect();
                return Ok((
                    Header {
                        fields,
                        width,
                        height,
                        points,
                        viewpoint,
                        data,
                    },
                    pos,
                ));
            }
            other => {
                return Err(DataError::pcd(
                    path,
                    "header",
                    format!("line {line_no}: unknown keyword `{other}`"),
                ));
            }
        }
    }
}

fn single(v: &[usize], path: &Path, what: &str) -> Result<usize> {
    match v {
        [x] => Ok(*x),
        _ => Err(DataError::pcd(
            path,
            what,
            format!("expected one number, got {}", v.len()),
        )),
    }
}

/// Where the fields we use sit in a point record.
struct FieldSlots {
    /// (byte offset in a binary record, value index in an ASCII line, size) of x, y, z.
    xyz: [(usize, usize, usize); 3],
    /// (byte offset, value index, type) of rgb/rgba.
    rgb: Option<(usize, usize, char)>,
    record_bytes: usize,
    record_values: usize,
}

fn locate_fields(h: &Header, path: &Path) -> Result<FieldSlots> {
    let (mut off, mut idx) = (0usize, 0usize);
    let mut xyz = [None; 3];
    let mut rgb = None;
    for f in &h.fields {
        let is_xyz = ["x", "y", "z"].iter().position(|n| *n == f.name);
        if let Some(k) = is_xyz {
            if f.ty != 'F' || !(f.size == 4 || f.size == 8) || f.count != 1 {
                return Err(DataError::pcd(
                    path,
                    format!("field {}", f.name),
                    format!(
                        "must be TYPE F, SIZE 4 or 8, COUNT 1 (got {} {} {})",
                        f.ty, f.size, f.count
                    ),
                ));
            }
            xyz[k] = Some((off, idx, f.size));
        } else if f.name == "rgb" || f.name == "rgba" {
            if f.size != 4 || f.count != 1 {
                return Err(DataError::pcd(
                    path,
                    format!("field {}", f.name),
                    format!("must be SIZE 4, COUNT 1 (got {} {})", f.size, f.count),
                ));
            }
            rgb = Some((off, idx, f.ty));
        }
        if ![1, 2, 4, 8].contains(&f.size) {
            return Err(DataError::pcd(
                path,
                format!("field {}", f.name),
                format!("SIZE {} is not 1, 2, 4 or 8", f.size),
            ));
        }
        // Checked: SIZE and COUNT come from the file, and a wrapped record size would make
        // the body-size checks below pass for a body that is far too short.
        off = f
            .size
            .checked_mul(f.count)
            .and_then(|b| b.checked_add(off))
            .ok_or_else(|| {
                DataError::pcd(
                    path,
                    format!("field {}", f.name),
                    format!("COUNT {} makes the point record overflow", f.count),
                )
            })?;
        idx = idx
            .checked_add(f.count)
            .ok_or_else(|| DataError::pcd(path, format!("field {}", f.name), "COUNT overflows"))?;
    }
    let get = |k: usize| {
        xyz[k].ok_or_else(|| {
            DataError::pcd(path, "FIELDS", format!("no `{}` field", ["x", "y", "z"][k]))
        })
    };
    Ok(FieldSlots {
        xyz: [get(0)?, get(1)?, get(2)?],
        rgb,
        record_bytes: off,
        record_values: idx,
    })
}

/// Parses PCD bytes; `path` is only for messages.
pub fn parse_pcd(bytes: &[u8], path: &Path, hint: LayoutHint) -> Result<PcdCloud> {
    let (h, data_start) = parse_header(bytes, path)?;
    let slots = locate_fields(&h, path)?;
    let n = h.points;
    let body = &bytes[data_start..];
    // Memory follows the file's size, not the numbers in its header: POINTS is checked
    // against the body before anything is allocated for it.
    check_body_holds_points(&h, &slots, body, path)?;
    let mut pts = vec![NO_RETURN; n];
    let mut cols: Option<Vec<u32>> = slots.rgb.map(|_| vec![0u32; n]);
    let mut rgb_unreadable = None;
    match h.data.as_str() {
        "binary" => {
            for i in 0..n {
                let rec = &body[i * slots.record_bytes..(i + 1) * slots.record_bytes];
                for (k, &(off, _, size)) in slots.xyz.iter().enumerate() {
                    pts[i][k] = read_float(&rec[off..off + size]);
                }
                if let (Some((off, _, _)), Some(c)) = (slots.rgb, cols.as_mut()) {
                    c[i] = u32::from_le_bytes(rec[off..off + 4].try_into().unwrap());
                }
            }
        }
        "binary_compressed" => {
            let raw = decompress_pcl_lzf(body, path)?;
            // Structure of arrays: each field's n values (times COUNT) one after another.
            let need = slots.record_bytes * n; // checked in check_body_holds_points
            if raw.len() != need {
                return Err(DataError::pcd(
                    path,
                    "DATA",
                    format!("decompressed {} bytes, {n} points need {need}", raw.len()),
                ));
            }
            let mut field_start = vec![0usize; h.fields.len()];
            let mut acc = 0;
            for (j, f) in h.fields.iter().enumerate() {
                field_start[j] = acc;
                acc += f.size * f.count * n;
            }
            // Offsets in `slots` are record offsets; find the field that starts there.
            let mut rec_off = 0;
            for (j, f) in h.fields.iter().enumerate() {
                for (k, &(off, _, size)) in slots.xyz.iter().enumerate() {
                    if off == rec_off {
                        for (i, p) in pts.iter_mut().enumerate() {
                            let s = field_start[j] + i * size;
                            p[k] = read_float(&raw[s..s + size]);
                        }
                    }
                }
                if let (Some((off, _, _)), Some(c)) = (slots.rgb, cols.as_mut())
                    && off == rec_off
                {
                    for (i, v) in c.iter_mut().enumerate() {
                        let s = field_start[j] + i * 4;
                        *v = u32::from_le_bytes(raw[s..s + 4].try_into().unwrap());
                    }
                }
                rec_off += f.size * f.count;
            }
        }
        "ascii" => {
            let text = std::str::from_utf8(body)
                .map_err(|_| DataError::pcd(path, "DATA", "ASCII body is not text"))?;
            let mut i = 0;
            for (line_no, line) in text.lines().enumerate() {
                let line = line.trim();
                if line.is_empty() {
                    continue;
                }
                if i >= n {
                    return Err(DataError::pcd(
                        path,
                        "DATA",
                        format!("more than POINTS = {n} data lines"),
                    ));
                }
                let toks: Vec<&str> = line.split_whitespace().collect();
                if toks.len() != slots.record_values {
                    return Err(DataError::pcd(
                        path,
                        "DATA",
                        format!(
                            "data line {} has {} values, FIELDS/COUNT need {}",
                            line_no + 1,
                            toks.len(),
                            slots.record_values
                        ),
                    ));
                }
                for (k, &(_, idx, _)) in slots.xyz.iter().enumerate() {
                    pts[i][k] = parse_ascii_float(toks[idx]).ok_or_else(|| {
                        DataError::pcd(
                            path,
                            ["x", "y", "z"][k],
                            format!("data line {}: `{}` is not a number", line_no + 1, toks[idx]),
                        )
                    })?;
                }
                if let (Some((_, idx, ty)), Some(c)) = (slots.rgb, cols.as_mut()) {
                    if ty == 'F' && toks[idx].to_ascii_lowercase().contains("nan") {
                        rgb_unreadable = Some(format!(
                            "data line {}: the float colour `{}` lost its bits in the text",
                            line_no + 1,
                            toks[idx]
                        ));
                        cols = None;
                        i += 1;
                        continue;
                    }
                    c[i] = parse_ascii_colour(toks[idx], ty).ok_or_else(|| {
                        DataError::pcd(
                            path,
                            "rgb",
                            format!(
                                "data line {}: `{}` is not a packed colour",
                                line_no + 1,
                                toks[idx]
                            ),
                        )
                    })?;
                }
                i += 1;
            }
            if i != n {
                return Err(DataError::pcd(
                    path,
                    "DATA",
                    format!("{i} data lines, POINTS says {n}"),
                ));
            }
        }
        other => {
            return Err(DataError::pcd(
                path,
                "DATA",
                format!("unknown encoding `{other}`"),
            ));
        }
    }
    // Non-finite coordinates are "no return" for every axis.
    for p in pts.iter_mut() {
        if !is_valid_point(p) {
            *p = NO_RETURN;
        }
    }
    let layout = decide_layout(&h, &pts, hint, path)?;
    let (iw, ih) = match layout {
        PcdLayout::Standard => (h.width, h.height),
        _ => (h.height, h.width),
    };
    let src_of = |pixel: usize| -> usize {
        match layout {
            PcdLayout::Standard | PcdLayout::RowsInWidthRowMajor => pixel,
            PcdLayout::Transposed => (pixel % iw) * ih + pixel / iw,
        }
    };
    let img_pts: Vec<[f32; 3]> = (0..n).map(|k| pts[src_of(k)]).collect();
    let rgb = cols.map(|c| {
        let mut data = Vec::with_capacity(3 * n);
        for k in 0..n {
            data.extend_from_slice(&unpack_rgb(c[src_of(k)]));
        }
        RgbImage {
            width: iw as u32,
            height: ih as u32,
            data,
        }
    });
    let cloud = OrganisedCloud::new(iw, ih, img_pts).expect("n = iw * ih by construction");
    Ok(PcdCloud {
        cloud,
        rgb,
        rgb_unreadable,
        viewpoint: h.viewpoint,
        layout,
    })
}

/// The largest output of LZF per input byte: a back-reference of 3 bytes copies at most
/// 264 (liblzf's format), so `88 x` the compressed size bounds any honest body.
const LZF_MAX_EXPANSION: usize = 88;

/// Refuses a header whose POINTS the body cannot hold, before the points are allocated.
fn check_body_holds_points(h: &Header, slots: &FieldSlots, body: &[u8], path: &Path) -> Result<()> {
    let n = h.points;
    let overflow = || {
        DataError::pcd(
            path,
            "POINTS",
            format!("{n} points of {} bytes overflow", slots.record_bytes),
        )
    };
    let need = slots.record_bytes.checked_mul(n).ok_or_else(overflow)?;
    match h.data.as_str() {
        "binary" if body.len() < need => Err(DataError::pcd(
            path,
            "DATA",
            format!(
                "binary body has {} bytes, {n} points need {need}",
                body.len()
            ),
        )),
        "binary_compressed" => {
            let sizes = |at: usize| {
                body.get(at..at + 4)
                    .map(|b| u32::from_le_bytes(b.try_into().unwrap()) as usize)
            };
            let (Some(csize), Some(usize_)) = (sizes(0), sizes(4)) else {
                return Err(DataError::pcd(
                    path,
                    "DATA",
                    "binary_compressed: body shorter than its 8-byte size header",
                ));
            };
            if usize_ != need {
                return Err(DataError::pcd(
                    path,
                    "DATA",
                    format!(
                        "binary_compressed: uncompressed size {usize_}, {n} points need {need}"
                    ),
                ));
            }
            if need > csize.min(body.len()).saturating_mul(LZF_MAX_EXPANSION) {
                return Err(DataError::pcd(
                    path,
                    "DATA",
                    format!(
                        "binary_compressed: {} compressed bytes cannot hold {n} points ({need} bytes)",
                        csize.min(body.len() - 8)
                    ),
                ));
            }
            Ok(())
        }
        // An ASCII point is at least one character and one separator per value.
        "ascii" if n.saturating_mul(slots.record_values.saturating_mul(2)) > body.len() + 1 => {
            Err(DataError::pcd(
                path,
                "DATA",
                format!(
                    "ASCII body has {} bytes, too few for POINTS = {n} lines of {} values",
                    body.len(),
                    slots.record_values
                ),
            ))
        }
        "binary" | "ascii" => Ok(()),
        other => Err(DataError::pcd(
            path,
            "DATA",
            format!("unknown encoding `{other}`"),
        )),
    }
}

fn read_float(b: &[u8]) -> f32 {
    match b.len() {
        4 => f32::from_le_bytes(b.try_into().unwrap()),
        _ => f64::from_le_bytes(b.try_into().unwrap()) as f32,
    }
}

fn parse_ascii_float(t: &str) -> Option<f32> {
    let l = t.to_ascii_lowercase();
    if l == "nan" || l == "-nan" || l == "nan(ind)" || l == "-nan(ind)" {
        return Some(f32::NAN);
    }
    t.parse::<f64>().ok().map(|v| v as f32)
}

fn parse_ascii_colour(t: &str, ty: char) -> Option<u32> {
    if ty != 'F' || t.bytes().all(|b| b.is_ascii_digit()) {
        // PCL >= 1.10 writes the packed u32 as an integer; U/I fields are integers.
        return t
            .parse::<u32>()
            .ok()
            .or_else(|| t.parse::<i64>().ok().map(|v| v as u32));
    }
    // A float whose bits are the colour; parse as f32 directly so denormals stay exact. A
    // `nan` never reaches here: its bits are lost (the caller marks the colours unreadable).
    t.parse::<f32>().ok().map(f32::to_bits)
}

/// PCL's `binary_compressed` body: `u32 compressed_size, u32 uncompressed_size`, then LZF.
/// LZF decompression is twenty lines, written here rather than adding a crate for it.
fn decompress_pcl_lzf(body: &[u8], path: &Path) -> Result<Vec<u8>> {
    let err = |m: &str| DataError::pcd(path, "DATA", format!("binary_compressed: {m}"));
    if body.len() < 8 {
        return Err(err("body shorter than its 8-byte size header"));
    }
    let csize = u32::from_le_bytes(body[0..4].try_into().unwrap()) as usize;
    let usize_ = u32::from_le_bytes(body[4..8].try_into().unwrap()) as usize;
    let input = body
        .get(8..8 + csize)
        .ok_or_else(|| err("compressed size past end of file"))?;
    let mut out: Vec<u8> = Vec::with_capacity(usize_);
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            let lit = input
                .get(ip..ip + len)
                .ok_or_else(|| err("literal run past end"))?;
            out.extend_from_slice(lit);
            ip += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input
                    .get(ip)
                    .ok_or_else(|| err("truncated back reference"))?
                    as usize;
                ip += 1;
            }
            let lo = *input
                .get(ip)
                .ok_or_else(|| err("truncated back reference"))? as usize;
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + lo + 1;
            if back > out.len() {
                return Err(err("back reference before start"));
            }
            let start = out.len() - back;
            for k in 0..len + 2 {
                let b = out[start + k];
                out.push(b);
            }
        }
        if out.len() > usize_ {
            return Err(err("output larger than announced"));
        }
    }
    if out.len() != usize_ {
        return Err(err("output size differs from the announced size"));
    }
    Ok(out)
}

fn decide_layout(h: &Header, pts: &[[f32; 3]], hint: LayoutHint, path: &Path) -> Result<PcdLayout> {
    match hint {
        LayoutHint::Explicit(l) => Ok(l),
        LayoutHint::Auto {
            image_width,
            image_height,
        } => {
            let (iw, ih) = (image_width as usize, image_height as usize);
            if h.width == iw && h.height == ih {
                Ok(PcdLayout::Standard)
            } else if h.width == ih && h.height == iw {
                if iw == ih {
                    return Ok(PcdLayout::Standard);
                }
                // Horizontal image neighbours are `ih` apart when transposed, 1 apart when
                // row-major; vertical ones 1 and `iw`. Compare the two non-unit strides.
                match (
                    median_neighbour_distance(pts, ih),
                    median_neighbour_distance(pts, iw),
                ) {
                    (Some(d_t), Some(d_r)) if d_r < d_t => Ok(PcdLayout::RowsInWidthRowMajor),
                    _ => Ok(PcdLayout::Transposed),
                }
            } else {
                Err(DataError::pcd(
                    path,
                    "WIDTH",
                    format!(
                        "WIDTH x HEIGHT = {} x {} matches neither {iw} x {ih} nor {ih} x {iw}",
                        h.width, h.height
                    ),
                ))
            }
        }
    }
}

/// Median 3D distance between points `stride` apart (valid pairs only, at most ~50 000
/// pairs sampled evenly).
fn median_neighbour_distance(pts: &[[f32; 3]], stride: usize) -> Option<f32> {
    if stride >= pts.len() {
        return None;
    }
    let pairs = pts.len() - stride;
    let step = (pairs / 50_000).max(1);
    let mut d: Vec<f32> = (0..pairs)
        .step_by(step)
        .filter_map(|i| {
            let (a, b) = (pts[i], pts[i + stride]);
            (is_valid_point(&a) && is_valid_point(&b)).then(|| {
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
        })
        .collect();
    if d.is_empty() {
        return None;
    }
    let m = d.len() / 2;
    Some(*d.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use motdetr_geometry::Intrinsics;

    /// A smooth surface (a tilted plane with a bump) seen by a small camera, with holes.
    fn test_view(w: u32, h: u32) -> (OrganisedCloud, RgbImage) {
        let cam = Intrinsics::new(
            40.0,
            40.0,
            (w as f64 - 1.0) / 2.0,
            (h as f64 - 1.0) / 2.0,
            w,
            h,
        )
        .unwrap();
        let depth: Vec<f32> = (0..w * h)
            .map(|i| {
                let (c, r) = ((i % w) as f32, (i / w) as f32);
                if (c as u32 + 3 * r as u32).is_multiple_of(11) {
                    f32::NAN
                } else {
                    0.5 + 0.01 * c + 0.002 * r
                }
            })
            .collect();
        let cloud = OrganisedCloud::from_depth(&depth, &cam).unwrap();
        let data = (0..w * h)
            .flat_map(|i| [(i * 7) as u8, (i * 13) as u8, 255 - i as u8])
            .collect();
        (cloud, RgbImage::new(w, h, data).unwrap())
    }

    fn same_cloud(a: &OrganisedCloud, b: &OrganisedCloud) {
        assert_eq!((a.width(), a.height()), (b.width(), b.height()));
        for (p, q) in a.points().iter().zip(b.points()) {
            for k in 0..3 {
                assert!(
                    p[k] == q[k] || (p[k].is_nan() && q[k].is_nan()),
                    "{p:?} vs {q:?}"
                );
            }
        }
    }

    #[test]
    fn round_trip_every_encoding_and_layout() {
        let dir = tempfile::tempdir().unwrap();
        let (cloud, rgb) = test_view(12, 7);
        let vp = [0.1, -0.2, 1.25, 0.5f64.sqrt(), 0.0, 0.5f64.sqrt(), 0.0];
        for enc in [PcdEncoding::Binary, PcdEncoding::Ascii] {
            for layout in [
                PcdLayout::Standard,
                PcdLayout::Transposed,
                PcdLayout::RowsInWidthRowMajor,
            ] {
                let p = dir.path().join(format!("{enc:?}-{layout:?}.pcd"));
                write_pcd(&p, &cloud, Some(&rgb), vp, enc, layout).unwrap();
                // Explicit layout.
                let back = read_pcd(&p, LayoutHint::Explicit(layout)).unwrap();
                same_cloud(&back.cloud, &cloud);
                assert_eq!(back.rgb.as_ref(), Some(&rgb));
                assert_eq!(back.viewpoint, vp);
                // Auto-detected from the image size.
                let auto = read_pcd(
                    &p,
                    LayoutHint::Auto {
                        image_width: 12,
                        image_height: 7,
                    },
                )
                .unwrap();
                assert_eq!(auto.layout, layout, "{enc:?}");
                same_cloud(&auto.cloud, &cloud);
                assert_eq!(auto.rgb.as_ref(), Some(&rgb));
            }
        }
        // Without colour.
        let p = dir.path().join("xyz.pcd");
        write_pcd(
            &p,
            &cloud,
            None,
            vp,
            PcdEncoding::Binary,
            PcdLayout::Standard,
        )
        .unwrap();
        let back = read_pcd(&p, LayoutHint::default()).unwrap();
        assert!(back.rgb.is_none());
        same_cloud(&back.cloud, &cloud);
    }

    #[test]
    fn header_is_pcl_style() {
        let dir = tempfile::tempdir().unwrap();
        let (cloud, rgb) = test_view(4, 3);
        let p = dir.path().join("a.pcd");
        write_pcd(
            &p,
            &cloud,
            Some(&rgb),
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            PcdEncoding::Binary,
            PcdLayout::Standard,
        )
        .unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let text = String::from_utf8_lossy(&bytes[..200]);
        assert!(text.contains("FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 4\nHEIGHT 3\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 12\nDATA binary\n"), "{text}");
        assert_eq!(unpack_rgb(pack_rgb([1, 2, 3]).to_bits()), [1, 2, 3]);
        assert_eq!(pack_rgb([255, 0, 0]).to_bits(), 0x00FF_0000);
    }

    #[test]
    fn pcl_ascii_integer_rgb_and_extra_fields() {
        let text = "VERSION .7\nFIELDS x y z normal_x rgb label\nSIZE 4 4 4 4 4 4\nTYPE F F F F F U\nCOUNT 1 1 1 1 1 1\n\
                    WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 0 16711680 5\nnan nan nan 0 4.2e-41 6\n";
        let c = parse_pcd(text.as_bytes(), Path::new("t.pcd"), LayoutHint::default()).unwrap();
        assert_eq!(c.cloud.points()[0], [1.0, 2.0, 3.0]);
        assert!(c.cloud.points()[1][0].is_nan());
        assert_eq!(c.rgb.as_ref().unwrap().pixel(0, 0), [255, 0, 0]);
        assert_eq!(c.viewpoint, [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn an_ascii_nan_colour_makes_the_colours_unreadable_not_white() {
        // PCL's float colour with alpha 255 and red 255 is a NaN: as text its bits are gone.
        let text = "VERSION .7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n\
                    WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 4.2e-41\n1 2 4 nan\n";
        let c = parse_pcd(text.as_bytes(), Path::new("t.pcd"), LayoutHint::default()).unwrap();
        assert_eq!(c.cloud.points()[1], [1.0, 2.0, 4.0], "the points are kept");
        assert_eq!(c.rgb, None);
        let why = c.rgb_unreadable.expect("the reason is kept");
        assert!(
            why.contains("data line 2") && why.contains("`nan`"),
            "{why}"
        );
        // A readable file says nothing.
        let fine = text.replace("nan", "4.2e-41");
        let c = parse_pcd(fine.as_bytes(), Path::new("t.pcd"), LayoutHint::default()).unwrap();
        assert!(c.rgb.is_some() && c.rgb_unreadable.is_none());
    }

    #[test]
    fn lzf_compressed_body() {
        // Two points, fields x y z (F4): SoA = x0 x1 y0 y1 z0 z1. Values chosen so the
        // stream can use a back reference: x = y = z = [1.0, 2.0].
        let mut raw = Vec::new();
        for _ in 0..3 {
            raw.extend_from_slice(&1.0f32.to_le_bytes());
            raw.extend_from_slice(&2.0f32.to_le_bytes());
        }
        // LZF: literal run of 8 bytes, then a back reference of 16 bytes at distance 8.
        let mut lzf = vec![7u8];
        lzf.extend_from_slice(&raw[..8]);
        let (len, back) = (16usize - 2, 8usize - 1);
        lzf.push((7 << 5) as u8 | (back >> 8) as u8);
        lzf.push((len - 7) as u8);
        lzf.push((back & 0xff) as u8);
        let mut file =
            b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nDATA binary_compressed\n"
                .to_vec();
        file.extend_from_slice(&(lzf.len() as u32).to_le_bytes());
        file.extend_from_slice(&(raw.len() as u32).to_le_bytes());
        file.extend_from_slice(&lzf);
        let c = parse_pcd(&file, Path::new("c.pcd"), LayoutHint::default()).unwrap();
        assert_eq!(c.cloud.points(), &[[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]);
    }

    #[test]
    fn corrupt_files_name_file_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let (cloud, rgb) = test_view(5, 4);
        let p = dir.path().join("broken.pcd");
        write_pcd(
            &p,
            &cloud,
            Some(&rgb),
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            PcdEncoding::Binary,
            PcdLayout::Standard,
        )
        .unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 10]).unwrap();
        let e = read_pcd(&p, LayoutHint::default()).unwrap_err().to_string();
        assert!(e.contains("broken.pcd") && e.contains("DATA"), "{e}");
        let cases = [
            (
                "FIELDS a b\nSIZE 4 4\nTYPE F F\nWIDTH 1\nDATA ascii\n1 2\n",
                "no `x` field",
            ),
            (
                "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
                "SIZE",
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n",
                "TYPE",
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 3\nDATA ascii\n1 2 3\n",
                "POINTS",
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nVIEWPOINT 0 0\nDATA ascii\n1 2 3\n",
                "VIEWPOINT",
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 two 3\n",
                "y",
            ),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n1 2 3\n",
                "DATA",
            ),
            ("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\n", "DATA"),
            (
                "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA lzma\n",
                "DATA",
            ),
        ];
        for (text, field) in cases {
            std::fs::write(&p, text).unwrap();
            let e = read_pcd(&p, LayoutHint::default()).unwrap_err().to_string();
            assert!(
                e.contains("broken.pcd") && e.contains(field),
                "{text:?} -> {e}"
            );
        }
        let e = read_pcd(&dir.path().join("none.pcd"), LayoutHint::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("none.pcd"), "{e}");
        // Wrong size for the known image.
        write_pcd(
            &p,
            &cloud,
            None,
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            PcdEncoding::Binary,
            PcdLayout::Standard,
        )
        .unwrap();
        let e = read_pcd(
            &p,
            LayoutHint::Auto {
                image_width: 9,
                image_height: 9,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("WIDTH"), "{e}");
    }
}
