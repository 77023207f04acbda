//! MOTChallenge 2D-box text files and `seqinfo.ini`.
//!
//! One box per line, comma separated, no header:
//! `frame,id,left,top,width,height,conf,x,y,z` (MOT15-MOT20; MOT17+ put the class
//! and visibility in columns 8 and 9). Frames are 1-based; boxes are pixels,
//! top-left corner plus size.
//!
//! What this reader accepts and refuses (each refusal names file and line):
//! * at least 6 columns (`conf` defaults to 1 when the 7th is absent); extra
//!   columns are allowed and must be numbers, as TrackEval converts whole rows
//!   to floats;
//! * spaces around fields and one trailing comma are tolerated (TrackEval's
//!   `skipinitialspace` and trailing-field handling); blank lines are skipped;
//! * lines end with `\n`, `\r\n` or a lone `\r` (old Mac files), mixed or not, as
//!   Python's universal newlines read them in TrackEval;
//! * a UTF-8 byte order mark is refused by name (TrackEval cannot read the first
//!   row either);
//! * `frame` an integer in `1..=`[`MAX_FRAMES`], `id` an integer (written `7` or `7.0`);
//! * coordinates finite, `width > 0`, `height > 0`, `conf` finite; `x + w`, `y + h`
//!   and the area finite too (a box of `1e200 x 1e200` would give NaN IoUs);
//! * an id at most once per frame;
//! * tracker files only ([`parse_tracker_str`], [`read_tracker_file`]): the class
//!   (column 8) at most 1 after truncation, as TrackEval requires;
//! * an empty (0-byte) file is valid and has no rows.
//!
//! Rows come back in file order: TrackEval keeps file order within a frame, and
//! that order decides ties in its assignments.

use std::path::Path;

use motdetr_geometry::BoxXywh;

use crate::error::MetricsError;
use crate::id_hash::IdMap;

/// The largest frame number and sequence length (`seqLength`, `--num-frames`) accepted:
/// one million frames, over 9 hours at 30 frames per second. The metrics lay a sequence
/// out frame by frame (about 100 bytes per frame, empty or not), so without a limit one
/// row with frame 1000000000 would ask for gigabytes; with it a sequence costs at most
/// about 100 MB beyond its rows, whatever the numbers in the file.
pub const MAX_FRAMES: usize = 1_000_000;

/// One line of a MOTChallenge file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotRow {
    /// 1-based frame number.
    pub frame: u32,
    /// Object (GT) or track (tracker) id; any integer, relabelled per sequence.
    pub id: i64,
    /// Top-left corner and size, in pixels.
    pub bbox: BoxXywh,
    /// Tracker: a score (no influence on the metrics). Ground truth: the
    /// "consider" flag; rows whose flag truncates to 0 are dropped, as TrackEval does.
    pub conf: f64,
}

impl MotRow {
    /// A row with `conf = 1`.
    pub fn new(frame: u32, id: i64, x: f64, y: f64, w: f64, h: f64) -> Self {
        Self {
            frame,
            id,
            bbox: BoxXywh::new(x, y, w, h),
            conf: 1.0,
        }
    }

    /// The row as a MOTChallenge line, `frame,id,x,y,w,h,conf,-1,-1,-1`, with
    /// full precision (Rust's shortest round-trip formatting), no newline.
    pub fn to_line(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},-1,-1,-1",
            self.frame, self.id, self.bbox.x, self.bbox.y, self.bbox.w, self.bbox.h, self.conf
        )
    }
}

/// Parses MOTChallenge text. `source` names the text in error messages (a path
/// or any label).
pub fn parse_str(text: &str, source: &str) -> Result<Vec<MotRow>, MetricsError> {
    parse_str_with_lines(text, source).map(|(rows, _)| rows)
}

/// [`parse_str`] plus each row's 1-based line number, so that an error found later (a row
/// after the sequence's last frame) can name the line too.
pub fn parse_str_with_lines(
    text: &str,
    source: &str,
) -> Result<(Vec<MotRow>, Vec<u32>), MetricsError> {
    parse_text(text, source, false)
}

/// [`parse_str`] for a tracker's output, which also checks the class column
/// (column 8) as TrackEval's MotChallenge2DBox does: a row whose class, cast to an
/// integer (`astype(int)`, truncation), is above 1 is refused ("Evaluation is only
/// valid for pedestrian class"); `-1` (unset), `0`, `1` and rows without a column 8
/// (class 1) are accepted. Ground truth is not checked: its classes only matter to
/// TrackEval's preprocessing, which these metrics do not run.
pub fn parse_tracker_str(text: &str, source: &str) -> Result<Vec<MotRow>, MetricsError> {
    parse_text(text, source, true).map(|(rows, _)| rows)
}

/// [`parse_tracker_str`] plus each row's 1-based line number.
pub fn parse_tracker_str_with_lines(
    text: &str,
    source: &str,
) -> Result<(Vec<MotRow>, Vec<u32>), MetricsError> {
    parse_text(text, source, true)
}

/// The class a tracker row may have: TrackEval raises when `max(classes) > 1` after
/// `astype(int)`. NaN compares false (numpy casts it to a negative integer, accepted).
fn class_error(class: f64) -> Option<String> {
    (class.trunc() > 1.0).then(|| {
        format!(
            "class (column 8) is {class}: evaluation is only valid for the pedestrian class \
             (1, or -1 / 0 for unset), as in TrackEval's MotChallenge2DBox"
        )
    })
}

fn parse_text(
    text: &str,
    source: &str,
    tracker: bool,
) -> Result<(Vec<MotRow>, Vec<u32>), MetricsError> {
    if text.starts_with(BOM) {
        return Err(MetricsError::Parse {
            source_name: source.to_string(),
            line: 1,
            message: bom_message(),
        });
    }
    let b = text.as_bytes();
    let mut rows = Vec::with_capacity(b.len() / 32);
    let mut lines: Vec<u32> = Vec::with_capacity(b.len() / 32);
    let mut pos = 0;
    let mut line_no = 0u32;
    // Lines as Python's universal newlines cut them (TrackEval opens the files in
    // text mode): at "\n", "\r\n" or a lone "\r"; no empty last line. Well-formed
    // lines are parsed in one pass from the buffer; any other line is cut out and
    // parsed (or refused, with a message) on its own.
    while pos < b.len() {
        line_no += 1;
        if let Some((row, class, next)) = parse_line_fast(b, pos) {
            if tracker && let Some(message) = class_error(class) {
                return Err(MetricsError::Parse {
                    source_name: source.to_string(),
                    line: line_no as usize,
                    message,
                });
            }
            rows.push(row);
            lines.push(line_no);
            pos = next;
            continue;
        }
        let end = b[pos..]
            .iter()
            .position(|&c| c == b'\n' || c == b'\r')
            .map_or(b.len(), |k| pos + k);
        let line = text[pos..end].trim_ascii();
        pos = end + 1 + (b.get(end) == Some(&b'\r') && b.get(end + 1) == Some(&b'\n')) as usize;
        if line.is_empty() {
            continue;
        }
        let parse_error = |message| MetricsError::Parse {
            source_name: source.to_string(),
            line: line_no as usize,
            message,
        };
        let (row, class) = parse_line(line).map_err(parse_error)?;
        if tracker && let Some(message) = class_error(class) {
            return Err(parse_error(message));
        }
        rows.push(row);
        lines.push(line_no);
    }
    check_unique_ids(&rows, &lines, source)?;
    Ok((rows, lines))
}

/// Reads and parses a MOTChallenge file.
pub fn read_file(path: impl AsRef<Path>) -> Result<Vec<MotRow>, MetricsError> {
    read_file_with_lines(path).map(|(rows, _)| rows)
}

/// [`read_file`] plus each row's 1-based line number ([`parse_str_with_lines`]).
pub fn read_file_with_lines(
    path: impl AsRef<Path>,
) -> Result<(Vec<MotRow>, Vec<u32>), MetricsError> {
    let (text, source) = read_text(path.as_ref())?;
    parse_str_with_lines(&text, &source)
}

/// Reads a tracker's output, checking its class column ([`parse_tracker_str`]).
pub fn read_tracker_file(path: impl AsRef<Path>) -> Result<Vec<MotRow>, MetricsError> {
    read_tracker_file_with_lines(path).map(|(rows, _)| rows)
}

/// [`read_tracker_file`] plus each row's 1-based line number.
pub fn read_tracker_file_with_lines(
    path: impl AsRef<Path>,
) -> Result<(Vec<MotRow>, Vec<u32>), MetricsError> {
    let (text, source) = read_text(path.as_ref())?;
    parse_tracker_str_with_lines(&text, &source)
}

/// A file's text and the name its errors give it.
fn read_text(path: &Path) -> Result<(String, String), MetricsError> {
    let text = std::fs::read_to_string(path).map_err(|source| MetricsError::Io {
        path: path.to_path_buf(),
        cause: source,
    })?;
    Ok((text, path.display().to_string()))
}

/// Rows as MOTChallenge text, one line each, in the given order.
pub fn to_text(rows: &[MotRow]) -> String {
    let mut s = String::with_capacity(rows.len() * 48);
    for r in rows {
        s.push_str(&r.to_line());
        s.push('\n');
    }
    s
}

/// Writes rows as a MOTChallenge file, atomically (`<path>.tmp`, then rename), creating
/// missing parent folders.
pub fn write_file(path: impl AsRef<Path>, rows: &[MotRow]) -> Result<(), MetricsError> {
    write_atomic(path.as_ref(), to_text(rows).as_bytes())
}

/// Writes `bytes` to `<path>.tmp`, then renames it to `path`, so that a reader never
/// sees half a file. Missing parent folders are created. On failure the `.tmp` is
/// removed (a half-written one would otherwise stay behind next to the output) and
/// `path` is left as it was.
///
/// Kept here rather than shared with `motdetr-data`'s writer: the metrics crate sits
/// below it and depends on `motdetr-geometry` only.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MetricsError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |cause| MetricsError::Io { path, cause }
    };
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
    }
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    let result = std::fs::write(&tmp, bytes)
        .map_err(io(&tmp))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(io(path)));
    if result.is_err() {
        // Best effort: the write's or rename's error is the one to report.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// One pass over a well-formed line starting at `b[start]`: comma-separated
/// numbers without spaces, numbers parsed while scanning. Returns the row, the
/// class (column 8; 1 when absent, as TrackEval assumes for trackers) and the
/// position after the line's end. `None` for anything unusual (spaces, tabs,
/// exponents, long numbers, a trailing comma, invalid values, an empty line...),
/// which then goes through [`parse_line`]: that one accepts the same lines with
/// the same results, and words the errors.
fn parse_line_fast(b: &[u8], start: usize) -> Option<(MotRow, f64, usize)> {
    let mut p = start;
    let mut ints = [0i64; 2];
    let mut values = [0f64; 8];
    let mut field = 0;
    loop {
        let (number, next) = number_at(b, p, field >= 2)?;
        p = next;
        match field {
            0 | 1 => ints[field] = number.integer()?,
            2..=7 => values[field] = number.value(),
            _ => {}
        }
        field += 1;
        match b.get(p) {
            Some(b',') if !at_line_end(b, p + 1) => p += 1,
            Some(b'\n') => {
                p += 1;
                break;
            }
            Some(b'\r') => {
                p += 1 + (b.get(p + 1) == Some(&b'\n')) as usize;
                break;
            }
            None => break,
            _ => return None,
        }
    }
    let [frame, id] = ints;
    let [_, _, x, y, w, h, conf, class] = values;
    let conf = if field >= 7 { conf } else { 1.0 };
    let class = if field >= 8 { class } else { 1.0 };
    // No `box_overflow` test needed: numbers of at most 15 digits cannot overflow.
    if field < 6 || frame < 1 || frame > MAX_FRAMES as i64 || !positive(w) || !positive(h) {
        return None;
    }
    let row = MotRow {
        frame: frame as u32,
        id,
        bbox: BoxXywh::new(x, y, w, h),
        conf,
    };
    Some((row, class, p))
}

/// Why a box with finite coordinates still cannot be evaluated: its corner
/// `x + w` / `y + h` or its area `(x1 - x0) * (y1 - y0)`, computed as the IoU computes
/// them (TrackEval's arithmetic), overflows to infinity (`1,1,0,0,1e200,1e200`). Such a
/// box gives NaN IoUs (`inf - inf` in the union), on which TrackEval's
/// `linear_sum_assignment` raises; here a NaN would be stored as an overlap and poison
/// every metric in silence. With both areas finite no IoU can be NaN (the intersection
/// is at most either area; a union that overflows gives IoU 0, as in TrackEval).
pub(crate) fn box_overflow(b: BoxXywh) -> Option<String> {
    let c = b.to_xyxy();
    let area = (c.x1 - c.x0) * (c.y1 - c.y0);
    (!area.is_finite()).then(|| {
        format!(
            "box {},{},{},{} is too large: its corner ({}, {}) or area {area} overflows \
             (the IoU would be NaN)",
            b.x, b.y, b.w, b.h, c.x1, c.y1
        )
    })
}

/// `v > 0`, false for NaN (a width or height must be a positive number).
#[inline(always)]
fn positive(v: f64) -> bool {
    v > 0.0
}

/// Whether `pos` is at the end of the line: end of text, "\n", "\r\n" or "\r".
#[inline(always)]
fn at_line_end(b: &[u8], pos: usize) -> bool {
    matches!(b.get(pos), None | Some(b'\n') | Some(b'\r'))
}

/// A UTF-8 byte order mark, as some Windows editors put at the start of a file.
const BOM: char = '\u{feff}';

fn bom_message() -> String {
    "the file starts with a UTF-8 byte order mark (BOM), which TrackEval cannot read \
     either (Python opens it as text without stripping the mark); save it without the BOM"
        .to_string()
}

/// The lines of `text` as Python's universal newlines cut them: at "\n", "\r\n" or a
/// lone "\r", the terminator removed, no empty last line.
fn universal_lines(text: &str) -> impl Iterator<Item = &str> {
    let mut rest = text;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let end = rest.find(['\n', '\r']).unwrap_or(rest.len());
        let line = &rest[..end];
        let skip = if rest[end..].starts_with("\r\n") {
            2
        } else {
            1
        };
        rest = &rest[(end + skip).min(rest.len())..];
        Some(line)
    })
}

/// A number as scanned: `[-]digits[.digits]`, at most 15 digits in all.
#[derive(Clone, Copy)]
struct Decimal {
    negative: bool,
    mantissa: u64,
    fraction_digits: usize,
}

impl Decimal {
    /// `mantissa / 10^fraction_digits`: both operands are exact in `f64`, so the
    /// one division is correctly rounded and the result is bit-identical to
    /// `str::parse::<f64>` (Clinger's fast path).
    #[inline(always)]
    fn value(self) -> f64 {
        let v = self.mantissa as f64 / POW10[self.fraction_digits];
        if self.negative { -v } else { v }
    }

    #[inline(always)]
    fn integer(self) -> Option<i64> {
        let v = self.mantissa as i64;
        (self.fraction_digits == 0).then_some(if self.negative { -v } else { v })
    }
}

/// Scans `[-]digits[.digits]` (the fraction only if `fraction`) at `b[p]`; at
/// most 15 digits, so the mantissa is exact. Returns the number and the position
/// after it. Boxes are written like `123.45`: nearly every number of a
/// MOTChallenge file takes this path.
#[inline(always)]
fn number_at(b: &[u8], mut p: usize, fraction: bool) -> Option<(Decimal, usize)> {
    let negative = p < b.len() && b[p] == b'-';
    p += negative as usize;
    let mut mantissa = 0u64;
    let int_start = p;
    while p < b.len() {
        let d = b[p].wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        mantissa = mantissa.wrapping_mul(10).wrapping_add(d as u64);
        p += 1;
    }
    let mut digits = p - int_start;
    let mut fraction_digits = 0;
    if fraction && p < b.len() && b[p] == b'.' {
        p += 1;
        let frac_start = p;
        while p < b.len() {
            let d = b[p].wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            mantissa = mantissa.wrapping_mul(10).wrapping_add(d as u64);
            p += 1;
        }
        fraction_digits = p - frac_start;
        digits += fraction_digits;
    }
    if digits == 0 || digits > 15 {
        return None;
    }
    Some((
        Decimal {
            negative,
            mantissa,
            fraction_digits,
        },
        p,
    ))
}

/// One line: the row and its class (column 8, 1 when absent).
fn parse_line(line: &str) -> Result<(MotRow, f64), String> {
    // MOTChallenge is comma separated; whitespace-only separation is accepted
    // too, as TrackEval's dialect sniffing would. No allocation on the good path:
    // this runs millions of times.
    let bytes = line.as_bytes();
    let comma = bytes.contains(&b',');
    // One trailing empty field ("...,1,") is dropped, as TrackEval does.
    let end = if comma && bytes.last() == Some(&b',') {
        bytes.len() - 1
    } else {
        bytes.len()
    };
    // Field boundaries of the first 7 fields in one pass over the bytes; the rest
    // (`x,y,z` or class/visibility) is validated afterwards.
    let mut head = [""; 7];
    let mut count = 0;
    let mut start = 0;
    let mut rest = end;
    let mut k = 0;
    while k <= end && count < 7 {
        let at_sep = k == end
            || if comma {
                bytes[k] == b','
            } else {
                bytes[k].is_ascii_whitespace()
            };
        if at_sep {
            let field = &line[start..k];
            if comma || !field.is_empty() {
                head[count] = field.trim_ascii();
                count += 1;
            }
            start = k + 1;
            if count == 7 {
                rest = k;
            }
        }
        k += 1;
    }
    if count < 6 {
        return Err(format!(
            "expected at least 6 comma-separated columns (frame,id,left,top,width,height), found {count}"
        ));
    }
    let frame = parse_frame(head[0])?;
    let id = parse_id(head[1])?;
    let x = parse_number(head[2], "left")?;
    let y = parse_number(head[3], "top")?;
    let w = parse_number(head[4], "width")?;
    let h = parse_number(head[5], "height")?;
    if !positive(w) || !positive(h) {
        return Err(format!("width and height must be > 0, found {w} x {h}"));
    }
    if let Some(message) = box_overflow(BoxXywh::new(x, y, w, h)) {
        return Err(message);
    }
    let conf = if count == 7 {
        parse_number(head[6], "conf")?
    } else {
        1.0
    };
    // Extra columns must be numbers (TrackEval converts whole rows to float).
    let mut class = 1.0;
    if rest < end {
        let extra = line[rest + 1..end]
            .split(move |c: char| {
                if comma {
                    c == ','
                } else {
                    c.is_ascii_whitespace()
                }
            })
            .filter(|f| comma || !f.is_empty())
            .map(str::trim_ascii);
        for (k, f) in extra.enumerate() {
            let Some(v) = fast_decimal(f).or_else(|| f.parse::<f64>().ok()) else {
                return Err(format!("column {} must be a number, found {f:?}", k + 8));
            };
            if k == 0 {
                class = v;
            }
        }
    }
    let row = MotRow {
        frame,
        id,
        bbox: BoxXywh::new(x, y, w, h),
        conf,
    };
    Ok((row, class))
}

fn parse_frame(s: &str) -> Result<u32, String> {
    let too_large = || {
        format!(
            "frame {s} is above the largest supported frame number {MAX_FRAMES} \
             (the metrics lay a sequence out frame by frame)"
        )
    };
    match s.parse::<i64>() {
        Ok(f) if (1..=MAX_FRAMES as i64).contains(&f) => Ok(f as u32),
        Ok(f) if f < 1 => Err(format!(
            "frame must be >= 1 (frames are 1-based), found {f}"
        )),
        Ok(_) => Err(too_large()),
        // Digits too many for an i64 are still a frame number, only a far too large one.
        Err(_) if !s.is_empty() && s.bytes().all(|c| c.is_ascii_digit()) => Err(too_large()),
        Err(_) => Err(format!("frame must be an integer, found {s:?}")),
    }
}

fn parse_id(s: &str) -> Result<i64, String> {
    if let Ok(id) = s.parse::<i64>() {
        return Ok(id);
    }
    // Some trackers write ids as floats ("7.0"); accept those when integral.
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(v as i64),
        _ => Err(format!("id must be an integer, found {s:?}")),
    }
}

fn parse_number(s: &str, what: &str) -> Result<f64, String> {
    if let Some(v) = fast_decimal(s) {
        return Ok(v);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("{what} must be a finite number, found {v}")),
        Err(_) => Err(format!("{what} must be a number, found {s:?}")),
    }
}

/// Exact powers of ten representable in `f64`.
const POW10: [f64; 16] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
];

/// [`number_at`] on a whole field: `Some` only when the field is such a number,
/// with `str::parse::<f64>`'s exact result; `None` sends it to `str::parse`.
fn fast_decimal(s: &str) -> Option<f64> {
    let (number, end) = number_at(s.as_bytes(), 0, true)?;
    (end == s.len()).then(|| number.value())
}

fn check_unique_ids(rows: &[MotRow], lines: &[u32], source: &str) -> Result<(), MetricsError> {
    let duplicate = |a: (i64, u32), b: (i64, u32), frame: u32| MetricsError::DuplicateIdInFile {
        source_name: source.to_string(),
        line: a.1.max(b.1) as usize,
        first_line: a.1.min(b.1) as usize,
        frame,
        id: a.0,
    };
    // Files are nearly always sorted by frame, so each frame's rows are
    // contiguous: remembering each id's last (frame, line) finds duplicates with
    // one lookup per row. Otherwise sort everything once.
    if rows.windows(2).all(|w| w[0].frame <= w[1].frame) {
        let mut last: IdMap<i64, (u32, u32)> = IdMap::default();
        for (r, &line) in rows.iter().zip(lines) {
            if let Some(prev) = last.insert(r.id, (r.frame, line))
                && prev.0 == r.frame
            {
                return Err(duplicate((r.id, prev.1), (r.id, line), r.frame));
            }
        }
        return Ok(());
    }
    let mut keys: Vec<(u32, i64, u32)> = rows
        .iter()
        .zip(lines)
        .map(|(r, &l)| (r.frame, r.id, l))
        .collect();
    keys.sort_unstable();
    match keys
        .windows(2)
        .find(|w| w[0].0 == w[1].0 && w[0].1 == w[1].1)
    {
        Some(w) => Err(duplicate((w[0].1, w[0].2), (w[1].1, w[1].2), w[0].0)),
        None => Ok(()),
    }
}

/// What `seqinfo.ini` says about a sequence (only `seqLength` is required).
#[derive(Debug, Clone, PartialEq)]
pub struct SeqInfo {
    pub name: Option<String>,
    pub seq_length: usize,
    pub frame_rate: Option<f64>,
    pub im_width: Option<u32>,
    pub im_height: Option<u32>,
}

/// Parses a `seqinfo.ini` text (`[Sequence]` section, `key=value` lines).
///
/// Hand-written rather than an INI crate: we need five keys of one section, and
/// Python's configparser conventions (case-insensitive keys, `=` or `:`, `;`/`#`
/// comments) fit in a few lines. As configparser (strict, its default, which
/// TrackEval uses) does, a section given twice or a key given twice within a section
/// (`seqLength` and `seqlength` are the same key) is an error naming the line,
/// not "the last one wins". Lines end with `\n`, `\r\n` or `\r` (universal newlines).
/// A leading byte order mark is refused by name: configparser, reading the file as
/// TrackEval opens it, does not strip it and then finds no section header.
pub fn parse_seqinfo(text: &str, path: &Path) -> Result<SeqInfo, MetricsError> {
    let err = |message: String| MetricsError::SeqInfo {
        path: path.to_path_buf(),
        message,
    };
    if text.starts_with(BOM) {
        return Err(err(format!("line 1: {}", bom_message())));
    }
    // First line of each section and of each (section, key), for the duplicate errors.
    let mut sections: std::collections::HashMap<String, usize> = Default::default();
    let mut keys: std::collections::HashMap<(String, String), usize> = Default::default();
    let mut section: Option<String> = None;
    let mut in_sequence = false;
    let mut seen_section = false;
    let mut seq_length = None;
    let mut info = SeqInfo {
        name: None,
        seq_length: 0,
        frame_rate: None,
        im_width: None,
        im_height: None,
    };
    for (i, raw) in universal_lines(text).enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with(';') || line.starts_with('#') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let name = name.trim().to_string();
            if let Some(first) = sections.insert(name.clone(), i + 1) {
                return Err(err(format!(
                    "line {}: section [{name}] appears a second time (first at line {first}); \
                     Python's configparser, with which TrackEval reads seqinfo.ini, refuses \
                     this too",
                    i + 1
                )));
            }
            in_sequence = name == "Sequence";
            seen_section |= in_sequence;
            section = Some(name);
            continue;
        }
        let Some(section) = &section else {
            continue;
        };
        if !in_sequence {
            // Other sections are not read, but a key given twice is refused there too,
            // as configparser does; a line without a delimiter stays tolerated.
            if let Some((key, _)) = line.split_once(['=', ':']) {
                let key = key.trim().to_lowercase();
                if let Some(first) = keys.insert((section.clone(), key.clone()), i + 1) {
                    return Err(duplicate_key(&err, i + 1, first, &key, section));
                }
            }
            continue;
        }
        let Some((key, value)) = line.split_once(['=', ':']) else {
            return Err(err(format!(
                "line {}: expected key=value, found {line:?}",
                i + 1
            )));
        };
        // configparser's `optionxform` lower-cases keys.
        let (key, value) = (key.trim().to_lowercase(), value.trim());
        if let Some(first) = keys.insert((section.clone(), key.clone()), i + 1) {
            return Err(duplicate_key(&err, i + 1, first, &key, section));
        }
        let bad = |what: &str| {
            err(format!(
                "line {}: {what} must be a number, found {value:?}",
                i + 1
            ))
        };
        match key.as_str() {
            "seqlength" => {
                let n = value.parse::<u64>().map_err(|_| bad("seqLength"))?;
                if n > MAX_FRAMES as u64 {
                    return Err(err(format!(
                        "line {}: seqLength {n} is above the largest supported sequence \
                         length {MAX_FRAMES}",
                        i + 1
                    )));
                }
                seq_length = Some(n as usize);
            }
            "name" => info.name = Some(value.to_string()),
            "framerate" => info.frame_rate = Some(value.parse().map_err(|_| bad("frameRate"))?),
            "imwidth" => info.im_width = Some(value.parse().map_err(|_| bad("imWidth"))?),
            "imheight" => info.im_height = Some(value.parse().map_err(|_| bad("imHeight"))?),
            _ => {}
        }
    }
    if !seen_section {
        return Err(err("no [Sequence] section".into()));
    }
    info.seq_length = seq_length.ok_or_else(|| err("[Sequence] has no seqLength".into()))?;
    Ok(info)
}

fn duplicate_key(
    err: &impl Fn(String) -> MetricsError,
    line: usize,
    first: usize,
    key: &str,
    section: &str,
) -> MetricsError {
    err(format!(
        "line {line}: key {key:?} appears a second time in section [{section}] (first at \
         line {first}; keys are case-insensitive); Python's configparser, with which \
         TrackEval reads seqinfo.ini, refuses this too"
    ))
}

/// Reads a `seqinfo.ini` file.
pub fn read_seqinfo(path: impl AsRef<Path>) -> Result<SeqInfo, MetricsError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| MetricsError::Io {
        path: path.to_path_buf(),
        cause: source,
    })?;
    parse_seqinfo(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err_text(text: &str) -> String {
        parse_str(text, "seq/gt.txt").unwrap_err().to_string()
    }

    #[test]
    fn parses_ten_columns_in_file_order() {
        let rows = parse_str(
            "2,5,1.5,2,10,20,0.9,-1,-1,-1\n1,3,0,0,1,1,1,-1,-1,-1\n",
            "x",
        )
        .unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(
            rows[0],
            MotRow {
                conf: 0.9,
                ..MotRow::new(2, 5, 1.5, 2.0, 10.0, 20.0)
            }
        );
        assert_eq!(rows[1].frame, 1);
    }

    #[test]
    fn six_columns_default_conf_and_tolerated_spacing() {
        let rows = parse_str("1, 7.0, 1, 2, 3, 4,\n\n  3 4 1\t1 2 2  \n", "x").unwrap();
        assert_eq!(rows[0].id, 7);
        assert_eq!(rows[0].conf, 1.0);
        assert_eq!(rows[1], MotRow::new(3, 4, 1.0, 1.0, 2.0, 2.0));
    }

    #[test]
    fn line_ends_blank_lines_and_spaces() {
        let text = "1,1,0,0,1,1\r\n\r\n  2,1,0,0,1,1  \r\n\n3, 1 ,0,0,1,1\n4,1,0,0,1,1";
        let rows = parse_str(text, "x").unwrap();
        assert_eq!(
            rows.iter().map(|r| r.frame).collect::<Vec<_>>(),
            vec![1, 2, 3, 4]
        );
        let e = parse_str("1,1,0,0,1,1\r\n\r\n2,1,0,0,1\r\n", "crlf.txt")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("crlf.txt:3:"), "{e}");
        let e = parse_str("1,1,0,0,1,1,\n2,1,0,0,1,1,,\n", "t.txt")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.txt:2:"), "{e}");
    }

    #[test]
    fn empty_file_is_valid() {
        assert!(parse_str("", "x").unwrap().is_empty());
    }

    #[test]
    fn errors_name_file_and_line() {
        let cases = [
            ("1,1,0,0,1\n", ":1:", "at least 6"),
            (
                "1,1,0,0,1,1\n1,2,0,0,1,abc\n",
                ":2:",
                "height must be a number",
            ),
            ("1,1,0,0,1,NaN\n", ":1:", "finite"),
            ("1,1,0,0,0,1\n", ":1:", "> 0"),
            ("1,1,0,0,-2,1\n", ":1:", "> 0"),
            ("1,1,0,0,1,1\n1,2,0,0,1e200,1e200\n", ":2:", "too large"),
            ("1,1,1e308,0,1.7e308,1\n", ":1:", "too large"),
            ("1,1,0,-1e308,2,1.5e308\n", ":1:", "too large"),
            ("0,1,0,0,1,1\n", ":1:", ">= 1"),
            ("1.5,1,0,0,1,1\n", ":1:", "frame must be an integer"),
            ("1,1.5,0,0,1,1\n", ":1:", "id must be an integer"),
            ("1,1,0,0,1,1,1,x\n", ":1:", "column 8"),
            ("1,1,0,0,1,1,1,-1,,\n", ":1:", "column 9"),
            ("1 1 0 0 1 1 1 -1 q\n", ":1:", "column 9"),
            (
                "1,1,0,0,1,1\n\n2,1,0,0,1,1\n1,1,5,5,1,1\n",
                ":4:",
                "first at line 1",
            ),
        ];
        for (text, line, what) in cases {
            let e = err_text(text);
            assert!(e.starts_with("seq/gt.txt"), "{e}");
            assert!(e.contains(line), "{text:?}: {e}");
            assert!(e.contains(what), "{text:?}: {e}");
        }
    }

    #[test]
    fn read_file_reports_missing_path() {
        let e = read_file("/nonexistent/gt.txt").unwrap_err().to_string();
        assert!(e.contains("/nonexistent/gt.txt"), "{e}");
    }

    #[test]
    fn write_file_creates_folders_and_leaves_no_tmp_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let rows = [MotRow::new(1, 1, 0.0, 0.0, 1.0, 1.0)];
        let path = dir.path().join("a/b/seq.txt");
        write_file(&path, &rows).unwrap();
        assert_eq!(read_file(&path).unwrap(), rows);
        assert!(!dir.path().join("a/b/seq.txt.tmp").exists());
        // The rename fails (a non-empty folder is in the way): the error names the
        // output, the folder is untouched and no `.tmp` is left behind.
        let blocked = dir.path().join("blocked");
        std::fs::create_dir_all(blocked.join("inside")).unwrap();
        let e = write_file(&blocked, &rows).unwrap_err().to_string();
        assert!(e.contains("blocked"), "{e}");
        assert!(blocked.join("inside").is_dir());
        assert!(!dir.path().join("blocked.tmp").exists());
        // A parent that is a file: the error names it.
        let file = dir.path().join("file");
        std::fs::write(&file, "x").unwrap();
        let e = write_file(file.join("seq.txt"), &rows)
            .unwrap_err()
            .to_string();
        assert!(e.contains("file"), "{e}");
    }

    #[test]
    fn lines_round_trip() {
        let rows = vec![
            MotRow {
                conf: 0.25,
                ..MotRow::new(1, 1000, 0.1, 0.2, 33.333, 1e-3)
            },
            MotRow::new(4, -3, -5.0, 7.0, 1.0, 2.0),
        ];
        assert_eq!(parse_str(&to_text(&rows), "x").unwrap(), rows);
    }

    #[test]
    fn fast_decimal_is_bit_identical_to_std() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut cases: Vec<String> = [
            "0",
            "-0",
            "1",
            "-1",
            "0.1",
            "123.45",
            "-5.5",
            "+2",
            ".5",
            "5.",
            "007.250",
            "999999999999999",
            "0.000000000000001",
            "1234567.89012345",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        for _ in 0..20000 {
            let digits = rng.random_range(1..16);
            let v: u64 = rng.random_range(0..10u64.pow(digits));
            let frac = rng.random_range(0..=digits as usize);
            let mut t = format!("{v:0width$}", width = digits as usize);
            t.insert(t.len() - frac, '.');
            cases.push(if rng.random::<bool>() {
                format!("-{t}")
            } else {
                t
            });
        }
        for c in &cases {
            let want: f64 = c.parse().unwrap();
            match fast_decimal(c) {
                Some(v) => assert_eq!(v.to_bits(), want.to_bits(), "{c}"),
                None => assert!(
                    c.starts_with('+') || c.chars().filter(char::is_ascii_digit).count() > 15,
                    "{c} should take the fast path"
                ),
            }
        }
        for bad in ["", "-", ".", "1e5", "1.2.3", "abc", "1,5", "nan", "inf"] {
            assert_eq!(fast_decimal(bad), None, "{bad}");
        }
    }

    #[test]
    fn typical_lines_take_the_fast_path() {
        for line in [
            "1,1,1341.01,318.21,48.51,120.7,0.48,-1,-1,-1",
            "12,1000,0,5.5,10,20,1,-1,-1,-1",
            "3,4,1,2,3,4",
            "3,4,1,2,3,4,1,1,0.75",
            "3,4,1,2,3,4,1,1,0.75\r",
            "3,4,1,2,3,4,1,1,0.75\r\n",
        ] {
            assert_eq!(
                parse_line_fast(line.as_bytes(), 0).map(|(_, _, e)| e),
                Some(line.len()),
                "{line}"
            );
        }
    }

    #[test]
    fn fast_and_general_line_parsers_agree() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let atoms = [
            "1",
            "12",
            "-3",
            "0",
            "7.5",
            "0.25",
            "-0.5",
            "1e2",
            "1.",
            ".5",
            " 4",
            "4 ",
            "x",
            "",
            "1234567890123456",
            "99.999",
            "00012.3400",
            "-",
            "3.0",
        ];
        for _ in 0..50000 {
            let cols = rng.random_range(4..12);
            let mut line: Vec<&str> = (0..cols)
                .map(|_| atoms[rng.random_range(0..atoms.len())])
                .collect();
            if rng.random::<f64>() < 0.7 {
                line[0] = "5";
                line[1] = "77";
            }
            let mut text = line.join(",");
            if rng.random::<f64>() < 0.1 {
                text.push(',');
            }
            let text = text.trim_ascii();
            if let Some((fast, class, end)) = parse_line_fast(text.as_bytes(), 0) {
                assert_eq!(end, text.len());
                assert_eq!(parse_line(text), Ok((fast, class)), "{text:?}");
            }
        }
    }

    /// TrackEval's MotChallenge2DBox refuses a tracker row of a class above 1 (after
    /// `astype(int)`); -1, 0, 1 and no column 8 are fine. Both line parsers agree, and
    /// the ground truth reader does not check classes.
    #[test]
    fn tracker_class_above_one_is_refused_naming_file_and_line() {
        let ok = "1,1,0,0,1,1,0.9,-1,-1,-1\n2,1,0,0,1,1,0.9,1,-1,-1\n3,1,0,0,1,1,0.9,0\n\
                  4,1,0,0,1,1,0.9\n5,1,0,0,1,1\n6,1,0,0,1,1,0.9,1.5,-1,-1\n7, 1, 0, 0, 1, 1, 1, 1\n";
        assert_eq!(parse_tracker_str(ok, "t.txt").unwrap().len(), 7);
        for (bad, class) in [
            ("8,1,0,0,1,1,0.9,2,-1,-1\n", "2"),
            ("8,1,0,0,1,1,0.9,7\n", "7"),
            ("8, 1, 0, 0, 1, 1, 0.9, 3, -1, -1\n", "3"),
            ("8,1,0,0,1,1,0.9,2.0e0,-1,-1\n", "2"),
        ] {
            let text = format!("{ok}{bad}");
            let e = parse_tracker_str(&text, "trk/seq.txt")
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("trk/seq.txt:8: class (column 8) is ")
                    && e.contains(&format!("is {class}:"))
                    && e.contains("pedestrian"),
                "{bad:?}: {e}"
            );
            assert_eq!(
                parse_str(&text, "gt.txt").unwrap().len(),
                8,
                "GT: not checked"
            );
        }
    }

    #[test]
    fn unsorted_files_still_catch_duplicates() {
        let e = err_text("2,1,0,0,1,1\n1,1,0,0,1,1\n2,1,0,0,1,1\n").to_string();
        assert!(e.contains(":3:") && e.contains("first at line 1"), "{e}");
    }

    #[test]
    fn seqinfo() {
        let p = Path::new("s/seqinfo.ini");
        let info = parse_seqinfo(
            "[Sequence]\nname=MOT17-02\nimDir=img1\nframeRate=30\nseqLength=600\nimWidth=1920\nimHeight=1080\nimExt=.jpg\n",
            p,
        )
        .unwrap();
        assert_eq!(info.seq_length, 600);
        assert_eq!(info.name.as_deref(), Some("MOT17-02"));
        assert_eq!(info.im_width, Some(1920));
        assert!(
            parse_seqinfo("[Sequence]\nname=a\n", p)
                .unwrap_err()
                .to_string()
                .contains("seqLength")
        );
        assert!(
            parse_seqinfo("seqLength=3\n", p)
                .unwrap_err()
                .to_string()
                .contains("[Sequence]")
        );
        let e = parse_seqinfo("[Sequence]\nseqLength=ten\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("s/seqinfo.ini") && e.contains("line 2"), "{e}");
        // A length the metrics cannot lay out is refused before anything is allocated.
        for n in ["1000001", "1000000000", "99999999999999999999"] {
            let e = parse_seqinfo(&format!("[Sequence]\n\nseqLength={n}\n"), p)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("s/seqinfo.ini") && e.contains("line 3") && e.contains("seqLength"),
                "{e}"
            );
        }
        let info = parse_seqinfo(&format!("[Sequence]\nseqLength={MAX_FRAMES}\n"), p).unwrap();
        assert_eq!(info.seq_length, MAX_FRAMES);
    }

    /// configparser (strict) refuses a key or a section given twice; so do we, naming
    /// both lines, instead of taking the last value.
    #[test]
    fn seqinfo_duplicates_bom_and_line_ends() {
        let p = Path::new("s/seqinfo.ini");
        let e = |text: &str| parse_seqinfo(text, p).unwrap_err().to_string();
        let d = e("[Sequence]\nseqLength=600\nname=a\nseqlength=700\n");
        assert!(
            d.starts_with("s/seqinfo.ini: line 4:")
                && d.contains("\"seqlength\" appears a second time")
                && d.contains("first at line 2"),
            "{d}"
        );
        let d = e("[Sequence]\nseqLength=600\n\n[Sequence]\nseqLength=700\n");
        assert!(
            d.contains("line 4: section [Sequence] appears a second time (first at line 1)"),
            "{d}"
        );
        let d = e("[Other]\nx=1\nX : 2\n[Sequence]\nseqLength=3\n");
        assert!(d.contains("line 3:") && d.contains("[Other]"), "{d}");
        // The same key in two sections is fine (configparser too).
        let info = parse_seqinfo("[Other]\nseqLength=1\n[Sequence]\nseqLength=3\n", p).unwrap();
        assert_eq!(info.seq_length, 3);
        // A BOM is named, not reported as a missing section.
        let d = e("\u{feff}[Sequence]\nseqLength=3\n");
        assert!(d.contains("line 1") && d.contains("byte order mark"), "{d}");
        // CR-only and mixed line ends are read as universal newlines.
        for text in [
            "[Sequence]\rname=a\rseqLength=7\r",
            "[Sequence]\r\nname=a\rseqLength=7",
            "[Sequence]\n\rname=a\r\n\nseqLength=7\n",
        ] {
            let info = parse_seqinfo(text, p).unwrap();
            assert_eq!(
                (info.seq_length, info.name.as_deref()),
                (7, Some("a")),
                "{text:?}"
            );
        }
        let d = e("[Sequence]\r\rseqLength=x\r");
        assert!(d.contains("line 3"), "{d}");
    }

    /// Lone "\r" line ends (old Mac files) are read like "\n" (TrackEval's universal
    /// newlines), in both parsers, and line numbers count them; a BOM is named.
    #[test]
    fn cr_only_line_ends_and_bom() {
        let want = parse_str("1,1,0,0,1,1\n2,1,0,0,1,1,0.5\n3, 2, 0, 0, 1, 1\n", "x").unwrap();
        for text in [
            "1,1,0,0,1,1\r2,1,0,0,1,1,0.5\r3, 2, 0, 0, 1, 1\r",
            "1,1,0,0,1,1\r2,1,0,0,1,1,0.5\r3, 2, 0, 0, 1, 1",
            "1,1,0,0,1,1,\r\r2,1,0,0,1,1,0.5\r\n3, 2, 0, 0, 1, 1 \r",
            "1,1,0,0,1,1\r\n2,1,0,0,1,1,0.5\n\r3, 2, 0, 0, 1, 1\n",
        ] {
            assert_eq!(parse_str(text, "x").unwrap(), want, "{text:?}");
        }
        let e = err_text("1,1,0,0,1,1\r\r2,1,0,0,1\r");
        assert!(
            e.starts_with("seq/gt.txt:3:") && e.contains("at least 6"),
            "{e}"
        );
        let e = err_text("1,1,0,0,1,1\r2,1,0,0,1,1\r1,1,5,5,1,1\r");
        assert!(
            e.starts_with("seq/gt.txt:3:") && e.contains("first at line 1"),
            "{e}"
        );
        let e = err_text("\u{feff}1,1,0,0,1,1\n");
        assert!(
            e.starts_with("seq/gt.txt:1:") && e.contains("byte order mark"),
            "{e}"
        );
    }

    /// Frame numbers above [`MAX_FRAMES`] are an error naming file and line, in both
    /// parsers (the fast path must not accept what the careful one refuses); frame
    /// MAX_FRAMES itself is a valid row.
    #[test]
    fn frames_beyond_the_limit_name_file_and_line() {
        for frame in [
            "1000001",
            "1000000000",
            "99999999999",
            "99999999999999999999999",
        ] {
            for tail in [",1,0,0,1,1\n", ", 1, 0, 0, 1, 1\n"] {
                let text = format!("1,1,0,0,1,1\n{frame}{tail}");
                let e = err_text(&text);
                assert!(
                    e.starts_with("seq/gt.txt:2:") && e.contains("above the largest"),
                    "{text:?}: {e}"
                );
            }
        }
        let rows = parse_str(&format!("{MAX_FRAMES},1,0,0,1,1\n"), "x").unwrap();
        assert_eq!(rows[0].frame as usize, MAX_FRAMES);
    }
}
