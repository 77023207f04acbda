//! Comparing models over repeated runs, as the paper's tables do: a two-sided
//! Welch t-test between every pair of models (p = 0.05) summarised by compact
//! letters, `a` for the best group; models that share a letter are not
//! significantly different.
//!
//! * [`welch_t_test`]: `scipy.stats.ttest_ind(a, b, equal_var=False)`; the p-value
//!   comes from `statrs`' Student's t distribution (its survival function, so
//!   small p-values keep their precision).
//! * [`compact_letter_display`]: the letters for "higher is better" (HOTA, AP)
//!   or "lower is better" (IDSW) metrics, by Piepho's insert-absorb algorithm
//!   with the sweep that removes redundant letters (Piepho 2004, "An algorithm
//!   for a letter-based representation of all-pairwise comparisons").
//!
//! Degenerate inputs, defined here because scipy answers NaN:
//! * fewer than 2 values in a group, or a NaN/infinite value: an error (a
//!   variance cannot be estimated, so no test is possible);
//! * a group whose values are all equal has exactly that value as mean and
//!   variance exactly 0 (a naive mean can round: ten times 0.1 averages to
//!   0.09999999999999999, which made equal constant samples differ);
//! * both groups with zero variance: different means are significant
//!   (`t = ±inf`, `p = 0`, as scipy), equal means are not (`t = 0`, `p = 1`,
//!   where scipy gives NaN); `df` is then undefined and reported as 1, as scipy.
//! * one group with zero variance: the ordinary Welch formula (finite).

use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::error::MetricsError;

/// The paper's significance level.
pub const PAPER_ALPHA: f64 = 0.05;

/// Result of a two-sided Welch t-test of `a` against `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WelchTest {
    /// `(mean_a - mean_b) / sqrt(var_a / n_a + var_b / n_b)` (sample variances, ddof = 1).
    pub t: f64,
    /// Welch-Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value.
    pub p_value: f64,
    pub mean_a: f64,
    pub mean_b: f64,
}

impl WelchTest {
    /// `p < alpha`.
    pub fn is_significant(&self, alpha: f64) -> bool {
        self.p_value < alpha
    }
}

/// Whether a larger or a smaller value of the metric is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    /// HOTA, MOTA, AP, ...
    Higher,
    /// IDSW, FP, ...
    Lower,
}

/// Mean and sample variance (ddof = 1), or an error naming the group.
fn mean_var(x: &[f64], what: &str) -> Result<(f64, f64), MetricsError> {
    if x.len() < 2 {
        return Err(MetricsError::Stats {
            what: what.to_string(),
            message: format!(
                "needs at least 2 values to estimate a variance, got {}",
                x.len()
            ),
        });
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(MetricsError::Stats {
            what: what.to_string(),
            message: format!("value [{i}] is {}", x[i]),
        });
    }
    if is_constant(x) {
        // Exactly 0, not the rounding residue of a naive mean (`[0.1; 10]` has mean
        // 0.09999999999999999 and variance ~2e-34 that way, which made two equal
        // constant samples "significantly different"); see [`mean`].
        return Ok((x[0], 0.0));
    }
    let n = x.len() as f64;
    let mean = mean(x);
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    Ok((mean, var))
}

/// All values equal (an empty slice is not constant).
fn is_constant(x: &[f64]) -> bool {
    x.first().is_some_and(|&x0| x.iter().all(|&v| v == x0))
}

/// The sample mean: the value itself for a constant sample, where the naive sum can
/// round away from it; otherwise the naive `sum / n`, unchanged, so that the
/// numbers compared with scipy (and the letters of existing tables) stay as they were.
fn mean(x: &[f64]) -> f64 {
    if is_constant(x) {
        x[0]
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Two-sided Welch t-test (unequal variances), as
/// `scipy.stats.ttest_ind(a, b, equal_var=False)`. See the module docs for
/// degenerate inputs.
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Result<WelchTest, MetricsError> {
    welch_named(a, b, "group a", "group b")
}

fn welch_named(
    a: &[f64],
    b: &[f64],
    name_a: &str,
    name_b: &str,
) -> Result<WelchTest, MetricsError> {
    let (mean_a, var_a) = mean_var(a, name_a)?;
    let (mean_b, var_b) = mean_var(b, name_b)?;
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (vna, vnb) = (var_a / na, var_b / nb);
    let se2 = vna + vnb;
    if se2 == 0.0 {
        // Both groups constant: scipy's df fallback is 1.
        let (t, p_value) = if mean_a == mean_b {
            (0.0, 1.0)
        } else if mean_a > mean_b {
            (f64::INFINITY, 0.0)
        } else {
            (f64::NEG_INFINITY, 0.0)
        };
        return Ok(WelchTest {
            t,
            df: 1.0,
            p_value,
            mean_a,
            mean_b,
        });
    }
    let df = se2 * se2 / (vna * vna / (na - 1.0) + vnb * vnb / (nb - 1.0));
    let t = (mean_a - mean_b) / se2.sqrt();
    let dist = StudentsT::new(0.0, 1.0, df).map_err(|e| MetricsError::Stats {
        what: format!("{name_a} vs {name_b}"),
        message: format!("Student's t with df = {df}: {e}"),
    })?;
    // sf(|t|) keeps precision for tiny p (1 - cdf would round to 0).
    let p_value = (2.0 * dist.sf(t.abs())).min(1.0);
    Ok(WelchTest {
        t,
        df,
        p_value,
        mean_a,
        mean_b,
    })
}

/// All pairwise Welch tests: `[n][n]`, entry `[i][j]` tests model i against j
/// (the diagonal is `None`).
pub fn pairwise_welch<S: AsRef<[f64]>>(
    samples: &[S],
) -> Result<Vec<Vec<Option<WelchTest>>>, MetricsError> {
    let n = samples.len();
    let mut out = vec![vec![None; n]; n];
    for i in 0..n {
        for j in 0..n {
            if i != j {
                out[i][j] = Some(welch_named(
                    samples[i].as_ref(),
                    samples[j].as_ref(),
                    &format!("model {i}"),
                    &format!("model {j}"),
                )?);
            }
        }
    }
    Ok(out)
}

/// Compact letters for models given their repeated measurements (one slice per
/// model): Welch tests between all pairs at `alpha` (the paper: 0.05), models
/// ranked by mean (best first for `better`), `a` for the group of the best.
/// Returns one string per model, in input order, e.g. `["a", "ab", "b"]`.
pub fn compact_letter_display<S: AsRef<[f64]>>(
    samples: &[S],
    better: Better,
    alpha: f64,
) -> Result<Vec<String>, MetricsError> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(MetricsError::InvalidParameter {
            name: "alpha",
            value: alpha,
            message: "must lie in (0, 1)",
        });
    }
    let tests = pairwise_welch(samples)?;
    let n = samples.len();
    // The tests' means, so that the ranking agrees with them.
    let means: Vec<f64> = samples.iter().map(|s| mean(s.as_ref())).collect();
    let mut ranking: Vec<usize> = (0..n).collect();
    // Stable: equal means keep the input order.
    ranking.sort_by(|&i, &j| {
        let o = means[i]
            .partial_cmp(&means[j])
            .unwrap_or(std::cmp::Ordering::Equal);
        match better {
            Better::Higher => o.reverse(),
            Better::Lower => o,
        }
    });
    let different: Vec<Vec<bool>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| tests[i][j].is_some_and(|t| t.is_significant(alpha)))
                .collect()
        })
        .collect();
    letters_from_significance(&ranking, &different)
}

/// The letters for a given ranking (`ranking[0]` is the best model's index) and
/// a symmetric "significantly different" matrix `[n][n]`. Returns one string per
/// model, in index order. Errors if more than 26 letters would be needed.
pub fn letters_from_significance(
    ranking: &[usize],
    different: &[Vec<bool>],
) -> Result<Vec<String>, MetricsError> {
    let n = ranking.len();
    let bad = |message: String| MetricsError::Stats {
        what: "letter display".to_string(),
        message,
    };
    if different.len() != n || different.iter().any(|row| row.len() != n) {
        return Err(bad(format!("the significance matrix must be {n} x {n}")));
    }
    let mut seen = vec![false; n];
    for &m in ranking {
        if m >= n || std::mem::replace(&mut seen[m], true) {
            return Err(bad("the ranking must be a permutation of 0..n".to_string()));
        }
    }
    if n == 0 {
        return Ok(Vec::new());
    }
    // Work in rank positions: column membership `col[r]` for the r-th best model.
    let diff = |r1: usize, r2: usize| {
        different[ranking[r1]][ranking[r2]] || different[ranking[r2]][ranking[r1]]
    };
    let mut columns: Vec<Vec<bool>> = vec![vec![true; n]];
    // Insert: split every column holding a significantly different pair.
    for r1 in 0..n {
        for r2 in r1 + 1..n {
            if !diff(r1, r2) {
                continue;
            }
            let mut next = Vec::with_capacity(columns.len() + 1);
            for col in columns {
                if col[r1] && col[r2] {
                    let mut without_r1 = col.clone();
                    without_r1[r1] = false;
                    let mut without_r2 = col;
                    without_r2[r2] = false;
                    next.push(without_r2);
                    next.push(without_r1);
                } else {
                    next.push(col);
                }
            }
            // Absorb: drop columns contained in another (keep the first of equals).
            columns = absorb(next);
        }
    }
    // Sweep: drop a letter from a model when every other member of that column
    // also shares another letter with it (and the model keeps a letter).
    for c in 0..columns.len() {
        for r in 0..n {
            if !columns[c][r] {
                continue;
            }
            let in_other = |a: usize, b: usize| {
                columns
                    .iter()
                    .enumerate()
                    .any(|(o, col)| o != c && col[a] && col[b])
            };
            let redundant =
                in_other(r, r) && (0..n).all(|k| k == r || !columns[c][k] || in_other(r, k));
            if redundant {
                columns[c][r] = false;
            }
        }
    }
    columns.retain(|col| col.iter().any(|&m| m));
    // Letter order: the column with the best-ranked member first.
    columns.sort_by_key(|col| (0..n).filter(|&r| col[r]).collect::<Vec<_>>());
    if columns.len() > 26 {
        return Err(bad(format!(
            "{} groups need more letters than a..z",
            columns.len()
        )));
    }
    let mut letters = vec![String::new(); n];
    for (c, col) in columns.iter().enumerate() {
        let letter = (b'a' + c as u8) as char;
        for r in 0..n {
            if col[r] {
                letters[ranking[r]].push(letter);
            }
        }
    }
    Ok(letters)
}

fn absorb(columns: Vec<Vec<bool>>) -> Vec<Vec<bool>> {
    let subset = |a: &[bool], b: &[bool]| a.iter().zip(b).all(|(&x, &y)| !x || y);
    let mut kept: Vec<Vec<bool>> = Vec::with_capacity(columns.len());
    for (i, col) in columns.iter().enumerate() {
        let absorbed = columns
            .iter()
            .enumerate()
            .any(|(j, other)| j != i && subset(col, other) && (col != other || j < i));
        if !absorbed {
            kept.push(col.clone());
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300) || a == b
    }

    /// `(a, b, t, p, df)`.
    type ScipyCase = (&'static [f64], &'static [f64], f64, f64, f64);

    /// From scipy 1.17.1 (numpy 1.26.4):
    /// `r = scipy.stats.ttest_ind(a, b, equal_var=False); r.statistic, r.pvalue, r.df`
    const SCIPY: [ScipyCase; 5] = [
        (
            &[60.1, 60.9, 59.8, 61.2, 60.0],
            &[45.5, 44.9, 45.8, 44.1, 45.8],
            35.73991414951407,
            6.554347385013746e-10,
            7.779096172141306,
        ),
        (
            &[1.0, 2.0, 3.0, 4.0],
            &[2.5, 2.9, 3.1, 3.6, 4.4, 5.0],
            -1.4370827272915347,
            0.20834574116684848,
            5.169717730312964,
        ),
        (
            &[0.51, 0.49, 0.50, 0.52, 0.48],
            &[0.50, 0.53, 0.49, 0.51, 0.52],
            -1.0,
            0.34659350708733416,
            8.0,
        ),
        (
            &[3.0, 3.0, 3.0],
            &[2.0, 4.0, 3.5, 5.0],
            -1.0,
            0.3910022189557705,
            3.0,
        ),
        (
            &[1.0, 2.0],
            &[5.0, 7.0],
            -4.024922359499621,
            0.09171033896595439,
            1.4705882352941178,
        ),
    ];

    #[test]
    fn welch_matches_scipy() {
        for (a, b, t, p, df) in SCIPY {
            let r = welch_t_test(a, b).unwrap();
            assert!(close(r.t, t, 1e-12), "t {} vs {t}", r.t);
            assert!(close(r.df, df, 1e-12), "df {} vs {df}", r.df);
            assert!(close(r.p_value, p, 1e-9), "p {} vs {p}", r.p_value);
            // Symmetric: swapping the groups flips t only.
            let s = welch_t_test(b, a).unwrap();
            assert_eq!((s.t, s.p_value), (-r.t, r.p_value));
        }
    }

    #[test]
    fn degenerate_inputs() {
        // scipy: ttest_ind([1,1,1], [2,2,2], equal_var=False) -> t=-inf, p=0.0, df=1.0
        let r = welch_t_test(&[1.0, 1.0, 1.0], &[2.0, 2.0, 2.0]).unwrap();
        assert_eq!((r.t, r.p_value, r.df), (f64::NEG_INFINITY, 0.0, 1.0));
        // scipy gives NaN here; defined as "no difference".
        let r = welch_t_test(&[1.0, 1.0], &[1.0, 1.0, 1.0]).unwrap();
        assert_eq!((r.t, r.p_value), (0.0, 1.0));
        // Equal constant samples whose naive mean rounds (ten times 0.1 sums to
        // 0.9999999999999999): still no difference, and the exact value as mean.
        for (a, b) in [
            (&[0.1; 10][..], &[0.1; 2][..]),
            (&[0.1; 2], &[0.1; 10]),
            (&[0.7; 3], &[0.7; 7]),
        ] {
            let r = welch_t_test(a, b).unwrap();
            assert_eq!((r.t, r.p_value, r.df), (0.0, 1.0, 1.0), "{a:?} {b:?}");
            assert_eq!((r.mean_a, r.mean_b), (a[0], b[0]));
        }
        assert_eq!(
            compact_letter_display(&[&[0.1; 10][..], &[0.1; 2]], Better::Higher, PAPER_ALPHA)
                .unwrap(),
            ["a", "a"]
        );
        // A constant sample against a different constant one is still significant.
        let r = welch_t_test(&[0.1; 10], &[0.1 + 1e-16; 2]).unwrap();
        assert_eq!((r.t, r.p_value), (f64::NEG_INFINITY, 0.0));
        let e = welch_t_test(&[1.0], &[1.0, 2.0]).unwrap_err().to_string();
        assert!(e.contains("group a") && e.contains("at least 2"), "{e}");
        assert!(welch_t_test(&[1.0, f64::NAN], &[1.0, 2.0]).is_err());
        assert!(welch_t_test(&[], &[1.0, 2.0]).is_err());
    }

    fn letters(ranking: &[usize], pairs: &[(usize, usize)], n: usize) -> Vec<String> {
        let mut d = vec![vec![false; n]; n];
        for &(i, j) in pairs {
            d[i][j] = true;
            d[j][i] = true;
        }
        letters_from_significance(ranking, &d).unwrap()
    }

    #[test]
    fn non_transitive_case_gives_a_ab_b() {
        // A ~ B, B ~ C, but A != C.
        assert_eq!(letters(&[0, 1, 2], &[(0, 2)], 3), ["a", "ab", "b"]);
        // The same with the input order shuffled (ranking says who is best).
        assert_eq!(letters(&[2, 0, 1], &[(2, 1)], 3), ["ab", "b", "a"]);
    }

    #[test]
    fn hand_made_letter_cases() {
        // All equal.
        assert_eq!(letters(&[0, 1, 2], &[], 3), ["a", "a", "a"]);
        // All different.
        assert_eq!(
            letters(&[1, 0, 2], &[(0, 1), (0, 2), (1, 2)], 3),
            ["b", "a", "c"]
        );
        // Paper, Real-Sort HOTA: 3D best, 2D ~ FairMOT.
        assert_eq!(letters(&[0, 2, 1], &[(0, 1), (0, 2)], 3), ["a", "b", "b"]);
        // Four models, 1 != 3 and 2 != 4 (1-based): a classic four-letter case.
        let l = letters(&[0, 1, 2, 3], &[(0, 2), (1, 3)], 4);
        assert_eq!(l, ["ab", "ac", "cd", "bd"]);
        // Chain 0 ~ 1 ~ 2 ~ 3 with only the ends far apart.
        let l = letters(&[0, 1, 2, 3], &[(0, 2), (0, 3), (1, 3)], 4);
        assert_eq!(l, ["a", "ab", "bc", "c"]);
        assert_eq!(letters(&[0], &[], 1), ["a"]);
        assert!(letters_from_significance(&[], &[]).unwrap().is_empty());
    }

    #[test]
    fn letters_respect_the_significance_exactly() {
        // Every random significance pattern on 5 models: models share a letter
        // iff they are not significantly different, every model has a letter.
        let n = 5;
        let pairs: Vec<(usize, usize)> = (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .collect();
        for mask in 0u32..(1 << pairs.len()) {
            let chosen: Vec<(usize, usize)> = pairs
                .iter()
                .enumerate()
                .filter(|(b, _)| mask & (1 << b) != 0)
                .map(|(_, &p)| p)
                .collect();
            let l = letters(&[0, 1, 2, 3, 4], &chosen, n);
            for &(i, j) in &pairs {
                let share = l[i].chars().any(|c| l[j].contains(c));
                assert_eq!(share, !chosen.contains(&(i, j)), "mask {mask}: {l:?}");
            }
            assert!(l.iter().all(|s| !s.is_empty()));
            assert!(l[0].starts_with('a'), "the best model carries `a`: {l:?}");
        }
    }

    #[test]
    fn letters_from_repetitions_higher_and_lower_is_better() {
        let best = [60.1, 60.9, 59.8, 61.2, 60.0];
        let mid = [45.5, 44.9, 45.8, 44.1, 45.8];
        let mid2 = [46.0, 45.1, 46.2, 45.5, 44.9];
        let worst = [31.0, 31.9, 30.8, 31.5, 31.7];
        let s = [&mid[..], &best, &worst, &mid2];
        assert_eq!(
            compact_letter_display(&s, Better::Higher, PAPER_ALPHA).unwrap(),
            ["b", "a", "c", "b"]
        );
        // Lower is better (IDSW-like): the order of groups flips.
        assert_eq!(
            compact_letter_display(&s, Better::Lower, PAPER_ALPHA).unwrap(),
            ["b", "c", "a", "b"]
        );
        let e = compact_letter_display(&[&[1.0][..], &[2.0, 3.0]], Better::Higher, 0.05)
            .unwrap_err()
            .to_string();
        assert!(e.contains("model 0"), "{e}");
        assert!(compact_letter_display(&s, Better::Higher, 1.5).is_err());
    }
}
