//! The table's rows: which tracker runs on which detections file.
//!
//! * every MOT-DETR detections file gives one **MOT-DETR** row, the paper's tracker (cosine
//!   distance of smoothed embeddings, Hungarian, gate 0.8, tracks kept for ever:
//!   `MotDetrConfig::default()`), named `MOT-DETR-3D (<model>)` or `MOT-DETR-2D (<model>)`
//!   after the file's `input`;
//! * every FairMOT detections file (`network: fairmot`) gives one **FairMOT** row in its
//!   place, `FairMOT (<model>)`, tracked by FairMOT's own association (JDE: box Kalman
//!   filter, fused embedding and motion cost, then IoU; `JdeConfig::default()`, the published
//!   thresholds, unless [`TrackerSettings`] lifts its two video rules), as the paper's
//!   FairMOT row;
//! * the **first 3D file** also feeds three baselines, so they see exactly the boxes,
//!   embeddings and positions MOT-DETR-3D saw and the comparison isolates association:
//!   `Hybrid (<model>)` (the authors' code: 0.5 x normalised Mahalanobis² + 0.5 x cosine,
//!   `HybridConfig::default()`), `SORT (<model>)` (IoU + box Kalman filter, min IoU 0.3,
//!   max age 3, `SortConfig::default()`) and `3D position (<model>)` (Mahalanobis on the
//!   3D Kalman filter, gate 7.82, `Position3dConfig::default()`).
//!
//! Without a 3D file there are no baselines (the 2D network predicts no positions).
//! [`TrackerSettings`] holds the association settings an evaluation may change.

use crate::{EvalError, Input, Network, ViewDetections};
use motdetr_data::sequences::sanitise_name;
use motdetr_track::{
    COSINE_GATE, HybridConfig, JdeMotion, PositionFilterParams, PositionNormalisation, Tracker,
    TrackerKind, TrackerOptions,
};
use serde::Serialize;

/// The association settings an evaluation may change from the track crate's defaults (the
/// paper's and the authors' values). A half-trained detector's embeddings and positions are
/// noisier or sharper than the paper's, so the gates and filter variances that suit them
/// differ; choose them on tuning plants, never on the test plants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackerSettings {
    /// Largest admissible cosine distance of MOT-DETR (paper: 0.8).
    pub cosine_gate: f64,
    /// The same for Hybrid, whose position gate also keeps tomatoes apart, so it may want
    /// a wider one than the appearance-only tracker.
    pub hybrid_cosine_gate: f64,
    /// Hybrid: weight `w` of the cosine term (1 = appearance only, with the position gate).
    pub hybrid_weight: f64,
    /// Hybrid: how the squared Mahalanobis term is scaled to `[0, 1]`.
    #[serde(serialize_with = "serialize_normalisation")]
    pub hybrid_normalisation: PositionNormalisation,
    /// The 3D position filter of every track: Hybrid's and 3D position's association, and
    /// every tracker's map (SORT associates on its own box filter).
    pub filter: PositionFilterParams,
    /// FairMOT's JDE: report new tracks from their first detection (published: `false`).
    pub jde_activate_at_birth: bool,
    /// FairMOT's JDE: the embedding stage's motion term (published: fused).
    #[serde(serialize_with = "serialize_jde_motion")]
    pub jde_motion: JdeMotion,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        let hybrid = HybridConfig::default();
        Self {
            cosine_gate: COSINE_GATE,
            hybrid_cosine_gate: COSINE_GATE,
            hybrid_weight: hybrid.weight,
            hybrid_normalisation: hybrid.normalisation,
            filter: PositionFilterParams::default(),
            jde_activate_at_birth: false,
            jde_motion: JdeMotion::Fused,
        }
    }
}

fn serialize_jde_motion<S: serde::Serializer>(m: &JdeMotion, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(m.name())
}

fn serialize_normalisation<S: serde::Serializer>(
    n: &PositionNormalisation,
    s: S,
) -> Result<S::Ok, S::Error> {
    s.serialize_str(match n {
        PositionNormalisation::MatrixMax => "max",
        PositionNormalisation::Gate => "gate",
    })
}

/// One row of the tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Method {
    /// Row name, e.g. `MOT-DETR-3D (tiny-3d)`.
    pub name: String,
    /// Folder name under `trackers/`, e.g. `motdetr-3d-tiny-3d`.
    pub slug: String,
    pub tracker: TrackerKind,
    /// Index of the detections file it runs on.
    pub detections: usize,
    /// Gates, hybrid weight and filter variances: the track crate's defaults unless the
    /// options say otherwise.
    pub settings: TrackerSettings,
}

impl Method {
    /// A fresh tracker (one per sequence): the track crate's defaults with this row's
    /// settings. Errors on an invalid setting, naming it and the row.
    pub fn build_tracker(&self) -> Result<Box<dyn Tracker>, EvalError> {
        let at = |source| EvalError::TrackerConfig {
            at: self.name.clone(),
            source,
        };
        let s = self.settings;
        let options = TrackerOptions {
            // Hybrid has a cosine gate of its own (see [`TrackerSettings`]).
            cosine_gate: Some(match self.tracker {
                TrackerKind::Hybrid => s.hybrid_cosine_gate,
                _ => s.cosine_gate,
            }),
            hybrid_weight: Some(s.hybrid_weight),
            normalisation: Some(s.hybrid_normalisation),
            filter: Some(s.filter),
            jde_activate_at_birth: Some(s.jde_activate_at_birth),
            jde_motion: Some(s.jde_motion),
            ..TrackerOptions::default()
        };
        self.tracker.build(&options).map_err(at)
    }
}

/// The rows for these detection sets, in table order: the MOT-DETR rows in file order,
/// then the baselines, all with `settings`. Errors (field `detections`) without sets, or
/// when two sets share a model label or labels that give one row's folder name (its slug)
/// to two rows (their names or tracker files would collide).
pub fn methods(
    sets: &[ViewDetections],
    settings: TrackerSettings,
) -> Result<Vec<Method>, EvalError> {
    if sets.is_empty() {
        return Err(EvalError::option(
            "detections",
            "holds no detection sets: nothing to evaluate",
        ));
    }
    let mut out = Vec::new();
    for (i, s) in sets.iter().enumerate() {
        if let Some(j) = sets[..i].iter().position(|o| o.model == s.model) {
            return Err(EvalError::option(
                "detections",
                format!(
                    "sets {} and {} both have model label `{}`; labels name the table rows and \
                     must differ",
                    j + 1,
                    i + 1,
                    s.model
                ),
            ));
        }
        let (name, prefix, tracker) = match s.network {
            Network::MotDetr => {
                let variant = s.input.label();
                let prefix = format!("motdetr-{variant}");
                (format!("MOT-DETR-{variant}"), prefix, TrackerKind::MotDetr)
            }
            Network::FairMot => ("FairMOT".into(), "fairmot".into(), TrackerKind::Jde),
        };
        out.push(Method {
            name: format!("{name} ({})", s.model),
            slug: slug(&format!("{prefix}-{}", s.model)),
            tracker,
            detections: i,
            settings,
        });
    }
    let motdetr_3d = |s: &ViewDetections| s.input == Input::ThreeD && s.network.is_motdetr();
    if let Some(i) = sets.iter().position(motdetr_3d) {
        let model = &sets[i].model;
        for (tracker, name, prefix) in [
            (TrackerKind::Hybrid, "Hybrid", "hybrid"),
            (TrackerKind::Sort, "SORT", "sort"),
            (TrackerKind::Position3d, "3D position", "position3d"),
        ] {
            out.push(Method {
                name: format!("{name} ({model})"),
                slug: slug(&format!("{prefix}-{model}")),
                tracker,
                detections: i,
                settings,
            });
        }
    }
    // Labels that differ can still give one folder name (`Tiny 3D`, `tiny_3d`: the slug is
    // lower-case and path-safe), and the rows' tracker files would overwrite each other.
    for (i, m) in out.iter().enumerate() {
        if let Some(o) = out[..i].iter().find(|o| o.slug == m.slug) {
            return Err(EvalError::option(
                "detections",
                format!(
                    "sets {} and {} (model labels `{}` and `{}`) give rows `{}` and `{}` the \
                     same folder name `{}`; the labels must differ in more than case and symbols",
                    o.detections + 1,
                    m.detections + 1,
                    sets[o.detections].model,
                    sets[m.detections].model,
                    o.name,
                    m.name,
                    m.slug
                ),
            ));
        }
    }
    Ok(out)
}

/// Lower-case, path-safe.
fn slug(s: &str) -> String {
    sanitise_name(&s.to_lowercase())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn set(model: &str, input: Input) -> ViewDetections {
        ViewDetections {
            model: model.into(),
            input,
            network: crate::detections::Network::MotDetr,
            dataset: String::new(),
            views: BTreeMap::new(),
            detected_from: None,
            source: None,
        }
    }

    #[test]
    fn rows_names_and_baselines_on_the_first_3d_set() {
        let d = TrackerSettings {
            cosine_gate: 0.1,
            ..TrackerSettings::default()
        };
        let m = methods(&[set("a 2d", Input::TwoD), set("b", Input::ThreeD)], d).unwrap();
        let names: Vec<&str> = m.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "MOT-DETR-2D (a 2d)",
                "MOT-DETR-3D (b)",
                "Hybrid (b)",
                "SORT (b)",
                "3D position (b)"
            ]
        );
        assert_eq!(m[0].slug, "motdetr-2d-a_2d");
        assert!(m[2..].iter().all(|m| m.detections == 1));
        assert!(m.iter().all(|m| m.settings == d));
        assert_eq!(methods(&[set("a", Input::TwoD)], d).unwrap().len(), 1);
        assert!(methods(&[set("a", Input::TwoD), set("a", Input::ThreeD)], d).is_err());
        assert!(methods(&[], d).is_err());
    }

    /// `Tiny 3D` and `tiny_3d` are different labels with one folder name: refused, naming
    /// both, rather than one row's tracker files overwriting the other's.
    #[test]
    fn labels_that_give_one_folder_name_are_refused_naming_both() {
        let d = TrackerSettings::default();
        let e = methods(
            &[set("Tiny 3D", Input::ThreeD), set("tiny_3d", Input::ThreeD)],
            d,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("`Tiny 3D`")
                && e.contains("`tiny_3d`")
                && e.contains("sets 1 and 2")
                && e.contains("`motdetr-3d-tiny_3d`"),
            "{e}"
        );
        // Another input or network gives another prefix, so the folders differ.
        let mut f = set("tiny_3d", Input::TwoD);
        f.network = Network::FairMot;
        let m = methods(&[set("Tiny 3D", Input::ThreeD), f], d).unwrap();
        assert_eq!(m[1].slug, "fairmot-tiny_3d");
        assert!(
            methods(
                &[set("Tiny 3D", Input::TwoD), set("tiny_3d", Input::ThreeD)],
                d
            )
            .is_ok()
        );
    }

    /// A FairMOT set gets a `FairMOT (<label>)` row tracked by JDE, beside the MOT-DETR
    /// rows, and never the 3D baselines.
    #[test]
    fn a_fairmot_set_gets_a_fairmot_row_with_the_jde_tracker() {
        let d = TrackerSettings::default();
        let mut f = set("fm", Input::TwoD);
        f.network = Network::FairMot;
        let m = methods(&[set("b", Input::ThreeD), f.clone()], d).unwrap();
        let rows: Vec<(&str, &str, TrackerKind)> = m
            .iter()
            .map(|m| (m.name.as_str(), m.slug.as_str(), m.tracker))
            .collect();
        assert_eq!(rows[1], ("FairMOT (fm)", "fairmot-fm", TrackerKind::Jde));
        assert_eq!(m.len(), 5, "MOT-DETR-3D, FairMOT, the three baselines on b");
        assert!(m.iter().filter(|m| m.detections == 1).count() == 1);
        let only = methods(&[f], d).unwrap();
        assert_eq!(only.len(), 1);
        only[0].build_tracker().unwrap();
    }
}
