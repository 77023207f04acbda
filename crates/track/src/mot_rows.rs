//! MOTChallenge result rows, the format TrackEval scores.

use motdetr_geometry::BoxXywh;
use std::fmt::Write;

/// `frame, id, left, top, width, height, conf, -1, -1, -1` (frame from 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotRow {
    pub frame: u32,
    pub id: u64,
    pub bbox: BoxXywh,
    pub conf: f64,
}

impl MotRow {
    /// One text line, without the newline. Floats print in Rust's shortest
    /// round-trip form, so a reader gets back exactly the detector's numbers.
    pub fn to_line(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},-1,-1,-1",
            self.frame, self.id, self.bbox.x, self.bbox.y, self.bbox.w, self.bbox.h, self.conf
        )
    }
}

/// All rows as the text of a MOTChallenge result file (one line per row, `\n`-ended).
pub fn to_mot_text(rows: &[MotRow]) -> String {
    let mut s = String::with_capacity(rows.len() * 48);
    for r in rows {
        let _ = writeln!(s, "{}", r.to_line());
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_format() {
        let r = MotRow {
            frame: 3,
            id: 12,
            bbox: BoxXywh::new(10.5, 20.0, 30.25, 40.0),
            conf: 0.9,
        };
        assert_eq!(r.to_line(), "3,12,10.5,20,30.25,40,0.9,-1,-1,-1");
        assert_eq!(to_mot_text(&[r, r]).lines().count(), 2);
    }
}
