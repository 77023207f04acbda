//! MOTChallenge ground truth in TrackEval's folder layout.
//!
//! ```text
//! BENCH/gt/<seq>/gt/gt.txt       frame,id,x,y,w,h,1,1,visibility   (frames from 1)
//! BENCH/gt/<seq>/seqinfo.ini     [Sequence] name, imDir, frameRate, seqLength, imWidth, imHeight, imExt
//! BENCH/seqmaps/<bench>.txt      "name" header, then one sequence name a line
//! ```
//! Columns 7-9 follow MOT17's ground truth: 7 = "consider" flag (1), 8 = class (1, the
//! class TrackEval keeps by default), 9 = visibility (the annotation's `visible_fraction`,
//! or 1). Score with TrackEval's MotChallenge2DBox:
//! `--GT_FOLDER BENCH/gt --SEQMAP_FILE BENCH/seqmaps/<bench>.txt --SKIP_SPLIT_FOL True`.

use crate::atomic::write_atomic;
use crate::error::{DataError, Result};
use std::fmt::Write as _;
use std::path::Path;

/// One ground-truth box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GtRow {
    /// 1-based frame.
    pub frame: u32,
    pub id: i64,
    /// `[x, y, w, h]` pixels.
    pub bbox: [f64; 4],
    pub visibility: f64,
}

impl GtRow {
    /// The MOTChallenge line (no newline), numbers in Rust's shortest exact form.
    pub fn to_line(&self) -> String {
        let [x, y, w, h] = self.bbox;
        format!(
            "{},{},{x},{y},{w},{h},1,1,{}",
            self.frame, self.id, self.visibility
        )
    }
}

/// Geometry of a sequence for `seqinfo.ini`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeqInfo {
    pub length: u32,
    pub width: u32,
    pub height: u32,
}

/// The text of `seqinfo.ini`.
pub fn seqinfo_text(name: &str, info: SeqInfo) -> String {
    format!(
        "[Sequence]\nname={name}\nimDir=img1\nframeRate=1\nseqLength={}\nimWidth={}\nimHeight={}\nimExt=.png\n",
        info.length, info.width, info.height
    )
}

/// Writes `gt_root/<name>/gt/gt.txt` and `gt_root/<name>/seqinfo.ini`. Rows are written
/// sorted by (frame, id); an id twice in a frame is an error naming the file.
pub fn write_sequence_gt(gt_root: &Path, name: &str, info: SeqInfo, rows: &[GtRow]) -> Result<()> {
    let gt_path = gt_root.join(name).join("gt").join("gt.txt");
    let mut rows = rows.to_vec();
    rows.sort_by_key(|r| (r.frame, r.id));
    let mut text = String::new();
    for (k, r) in rows.iter().enumerate() {
        if r.frame == 0 || r.frame > info.length {
            return Err(DataError::invalid(
                &gt_path,
                "frame",
                format!("frame {} outside 1..={}", r.frame, info.length),
            ));
        }
        if k > 0 && rows[k - 1].frame == r.frame && rows[k - 1].id == r.id {
            return Err(DataError::invalid(
                &gt_path,
                "id",
                format!("id {} twice in frame {}", r.id, r.frame),
            ));
        }
        let _ = writeln!(text, "{}", r.to_line());
    }
    write_atomic(&gt_path, text.as_bytes())?;
    write_atomic(
        &gt_root.join(name).join("seqinfo.ini"),
        seqinfo_text(name, info).as_bytes(),
    )
}

/// Writes a TrackEval seqmap: `name` header and one sequence a line.
pub fn write_seqmap(path: &Path, names: &[String]) -> Result<()> {
    let mut text = String::from("name\n");
    for n in names {
        text.push_str(n);
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_contents() {
        let dir = tempfile::tempdir().unwrap();
        let rows = [
            GtRow {
                frame: 2,
                id: 5,
                bbox: [1.0, 2.5, 3.0, 4.0],
                visibility: 0.5,
            },
            GtRow {
                frame: 1,
                id: 7,
                bbox: [10.0, 20.0, 30.0, 40.0],
                visibility: 1.0,
            },
        ];
        let info = SeqInfo {
            length: 2,
            width: 960,
            height: 540,
        };
        write_sequence_gt(dir.path(), "plant_001", info, &rows).unwrap();
        let gt = std::fs::read_to_string(dir.path().join("plant_001/gt/gt.txt")).unwrap();
        assert_eq!(gt, "1,7,10,20,30,40,1,1,1\n2,5,1,2.5,3,4,1,1,0.5\n");
        let ini = std::fs::read_to_string(dir.path().join("plant_001/seqinfo.ini")).unwrap();
        assert!(ini.contains("seqLength=2\n") && ini.starts_with("[Sequence]\n"));
        let dup = [rows[0], rows[0]];
        let e = write_sequence_gt(dir.path(), "x", info, &dup)
            .unwrap_err()
            .to_string();
        assert!(e.contains("gt.txt") && e.contains("twice"), "{e}");
    }
}
