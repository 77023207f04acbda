//! The metric columns of the tables: which number, which direction is better, and how it
//! is shown. Shared by the Table 3 and Table 6 writers so both read the same values.

use crate::repetition::{MethodResult, RepResult};
use motdetr_metrics::stats::Better;

/// One metric column.
pub struct Column {
    /// Header in the tables (`HOTA`, `Map err (m)`, ...) and base of the CSV field names.
    pub header: &'static str,
    /// CSV-safe name.
    pub key: &'static str,
    pub better: Better,
    /// Display scale: 100 for fractions shown in %, 1 otherwise.
    pub scale: f64,
    /// Decimals shown in the Markdown table.
    pub decimals: usize,
    value: fn(&MethodResult) -> f64,
}

impl Column {
    /// The value in display units (percent for fractions).
    pub fn display_value(&self, m: &MethodResult) -> f64 {
        (self.value)(m) * self.scale
    }

    /// `<value>` with the column's decimals, `–` for NaN (not available).
    pub fn format(&self, v: f64) -> String {
        if v.is_finite() {
            format!("{v:.*}", self.decimals)
        } else {
            "–".to_string()
        }
    }
}

fn metric(m: &MethodResult, key: &str) -> f64 {
    m.combined.get(key).copied().unwrap_or(f64::NAN)
}

/// The paper's Table 3 columns, then the 3D map's localisation and count errors.
pub const COLUMNS: [Column; 8] = [
    Column {
        header: "HOTA",
        key: "HOTA",
        better: Better::Higher,
        scale: 100.0,
        decimals: 2,
        value: |m| metric(m, "HOTA"),
    },
    Column {
        header: "LocA",
        key: "LocA",
        better: Better::Higher,
        scale: 100.0,
        decimals: 2,
        value: |m| metric(m, "LocA"),
    },
    Column {
        header: "DetA",
        key: "DetA",
        better: Better::Higher,
        scale: 100.0,
        decimals: 2,
        value: |m| metric(m, "DetA"),
    },
    Column {
        header: "AssA",
        key: "AssA",
        better: Better::Higher,
        scale: 100.0,
        decimals: 2,
        value: |m| metric(m, "AssA"),
    },
    Column {
        header: "MOTA",
        key: "MOTA",
        better: Better::Higher,
        scale: 100.0,
        decimals: 2,
        value: |m| metric(m, "MOTA"),
    },
    Column {
        header: "IDSW",
        key: "IDSW",
        better: Better::Lower,
        scale: 1.0,
        decimals: 1,
        value: |m| metric(m, "IDSW"),
    },
    Column {
        header: "Map err (m)",
        key: "map_error_m",
        better: Better::Lower,
        scale: 1.0,
        decimals: 4,
        value: |m| m.map.mean_error_m,
    },
    Column {
        header: "Count err",
        key: "count_error",
        better: Better::Lower,
        scale: 1.0,
        decimals: 2,
        value: |m| m.map.abs_count_error,
    },
];

/// The values of method `m` in `column` over the repetitions, in repetition order.
pub fn samples(reps: &[RepResult], m: usize, column: &Column) -> Vec<f64> {
    reps.iter()
        .map(|r| column.display_value(&r.methods[m]))
        .collect()
}

/// Mean and sample standard deviation (ddof 1; NaN for fewer than two values). NaN when
/// any value is NaN (a metric not available in some repetition).
pub fn mean_sd(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let sd = if x.len() < 2 {
        f64::NAN
    } else {
        (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)).sqrt()
    };
    (mean, sd)
}

/// One experiment's repetitions (clean, or at one noise level).
#[derive(Debug, Clone)]
pub struct ExperimentResults {
    pub experiment: motdetr_data::Experiment,
    pub reps: Vec<RepResult>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_sd_and_format() {
        let (m, s) = mean_sd(&[1.0, 2.0, 3.0]);
        assert_eq!((m, s), (2.0, 1.0));
        assert!(mean_sd(&[1.0]).1.is_nan());
        assert!(mean_sd(&[1.0, f64::NAN]).0.is_nan());
        assert_eq!(COLUMNS[0].format(60.404), "60.40");
        assert_eq!(COLUMNS[6].format(f64::NAN), "–");
    }
}
