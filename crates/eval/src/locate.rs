//! Positions and boxes from a view's depth: the 3D position of every detection recomputed
//! with a chosen rule ([`Locator`]), and every box tightened to the fruit the depth shows in
//! it ([`motdetr_geometry::depth_refined_box`]).
//!
//! A detector writes each position as it sees fit (the trained model uses the authors' mean
//! of the points in the box's central half); recomputing puts the positions of any file, a
//! model's or another detector's, on one rule, so trackers can be compared on the rule alone.
//! The mean is pulled far back by background points that leak into the box of a tomato at
//! a leaf's edge or behind a box that is a little off; the median stays on the fruit while
//! more than half the points are on it. Both give a point on the visible surface (evaluate
//! with a centre shift of 1 to move it to the centre). [`Locator::Sphere`] fits a
//! fruit-sized sphere to the points of the whole box ([`motdetr_geometry::detection_sphere`])
//! and gives its centre; where no sphere fits (a few points, a fruit mostly hidden), the
//! median moved one box radius along the viewing ray, so every position is a centre
//! estimate (evaluate with a centre shift of 0).
//!
//! [`ViewDepth`] does one view (what the online [`crate::Pipeline`] calls per frame);
//! [`locate`] and [`refine_boxes`] do every view of a detections file.

use crate::{EvalError, ViewDetection, ViewDetections};
use motdetr_data::{Dataset, ViewRecord};
use motdetr_geometry::{
    BoxXywh, DepthBoxRefine, OrganisedCloud, PositionReducer, SphereFit, depth_refined_box,
    detection_position, detection_sphere, towards_centre,
};
use motdetr_track::nalgebra::Point3;
use std::collections::BTreeMap;

/// How a detection's position is computed from the depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Locator {
    /// A point of the box's central half (on the visible surface).
    Surface(PositionReducer),
    /// The centre of a sphere fitted to the box, else the median moved to the centre.
    Sphere(SphereFit),
}

/// What [`locate`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LocateCounts {
    pub detections: usize,
    /// Detections given a position.
    pub located: usize,
    /// Of those, sphere centres ([`Locator::Sphere`] only).
    pub spheres: usize,
}

/// One view's depth as the rules need it: the world-frame organised cloud (`height x width`
/// points, metres), the camera centre (world, metres) and the focal length `fx` (pixels).
pub struct ViewDepth {
    pub cloud: OrganisedCloud,
    pub camera: Point3<f64>,
    pub fx: f64,
}

impl ViewDepth {
    /// `None` for a view without depth (or whose depth does not match its camera).
    pub fn of(view: &ViewRecord) -> Option<Self> {
        Some(Self {
            cloud: view.cloud_camera()?.to_world(&view.pose),
            camera: view.pose.centre(),
            fx: view.intrinsics.fx(),
        })
    }

    /// The position of `bbox` (pixels) by `locator` (world, metres), `None` where the box
    /// holds no valid point; the flag says it is a sphere centre.
    pub fn position(&self, bbox: BoxXywh, locator: Locator) -> (Option<[f64; 3]>, bool) {
        match locator {
            Locator::Surface(reducer) => (detection_position(&self.cloud, bbox, reducer), false),
            Locator::Sphere(fit) => {
                // The median surface point gives the distance for the box's radius range,
                // and the fallback.
                let Some(p) = detection_position(&self.cloud, bbox, PositionReducer::Median) else {
                    return (None, false);
                };
                let surface = Point3::from(p);
                let fit = fit.for_box(bbox, (surface - self.camera).norm(), self.fx);
                match detection_sphere(&self.cloud, bbox, &fit, Some(&self.camera)) {
                    Some(s) => (Some(s.centre.coords.into()), true),
                    None => {
                        let c = towards_centre(surface, self.camera, bbox, self.fx, 1.0);
                        (Some(c.coords.into()), false)
                    }
                }
            }
        }
    }

    /// `dets` with every position recomputed by `locator`; counts added to `counts`.
    pub fn locate(
        &self,
        dets: &[ViewDetection],
        locator: Locator,
        counts: &mut LocateCounts,
    ) -> Vec<ViewDetection> {
        dets.iter()
            .map(|d| {
                let mut d = d.clone();
                let (position, sphere) = self.position(d.bbox_xywh(), locator);
                d.position = position;
                counts.detections += 1;
                counts.located += usize::from(position.is_some());
                counts.spheres += usize::from(sphere);
                d
            })
            .collect()
    }

    /// `dets` with every box tightened to the fruit the depth shows in it (a box the rule
    /// cannot refine is kept); `refined` counts the boxes changed. Positions, scores and
    /// embeddings are copied: the positions belong to the old boxes, so locate them again.
    pub fn refine_boxes(
        &self,
        dets: &[ViewDetection],
        settings: &DepthBoxRefine,
        refined: &mut usize,
    ) -> Vec<ViewDetection> {
        dets.iter()
            .map(|d| {
                let mut d = d.clone();
                if let Some(b) =
                    depth_refined_box(&self.cloud, d.bbox_xywh(), self.camera, self.fx, settings)
                {
                    d.bbox = [b.x, b.y, b.w, b.h];
                    *refined += 1;
                }
                d
            })
            .collect()
    }
}

/// `set` with each view's detections replaced by `f(depth, detections)`: the loop that
/// [`locate`] and [`refine_boxes`] share. A view the dataset lacks, or one without depth, is
/// an error naming it. The result keeps `set`'s label, input and source.
pub(crate) fn map_views(
    set: &ViewDetections,
    dataset: &Dataset,
    what: &str,
    mut f: impl FnMut(&ViewDepth, &[ViewDetection]) -> Vec<ViewDetection>,
) -> Result<ViewDetections, EvalError> {
    let mut views = BTreeMap::new();
    for (name, dets) in &set.views {
        let index = dataset.index_of(name).ok_or_else(|| {
            set.error(format!(
                "view `{name}` is not in {}",
                dataset.dir().display()
            ))
        })?;
        let view = dataset
            .view(index)
            .map_err(|e| EvalError::data(format!("view `{name}`"), e))?;
        let depth = ViewDepth::of(&view).ok_or_else(|| EvalError::Dataset {
            dir: dataset.dir().to_path_buf(),
            message: format!("view `{name}` has no depth, so its detections cannot be {what}"),
        })?;
        views.insert(name.clone(), f(&depth, dets));
    }
    Ok(ViewDetections {
        views,
        ..set.clone_meta()
    })
}

impl ViewDetections {
    /// An empty set with this set's label, input, dataset and source; without its
    /// `detected_from`, because the new set is no longer the network's pass as it came out.
    pub(crate) fn clone_meta(&self) -> ViewDetections {
        ViewDetections {
            model: self.model.clone(),
            input: self.input,
            network: self.network,
            dataset: self.dataset.clone(),
            views: BTreeMap::new(),
            detected_from: None,
            source: self.source.clone(),
        }
    }
}

/// `set` with every position recomputed from `dataset`'s depth by `locator` (`None` where
/// the box holds no valid point, as the detector does), and what was done.
pub fn locate(
    set: &ViewDetections,
    dataset: &Dataset,
    locator: Locator,
) -> Result<(ViewDetections, LocateCounts), EvalError> {
    let mut counts = LocateCounts::default();
    let out = map_views(set, dataset, "located", |depth, dets| {
        depth.locate(dets, locator, &mut counts)
    })?;
    Ok((out, counts))
}

/// `set` with every box tightened to the fruit the depth shows in it (see
/// [`ViewDepth::refine_boxes`]), and the number of boxes changed.
pub fn refine_boxes(
    set: &ViewDetections,
    dataset: &Dataset,
    settings: &DepthBoxRefine,
) -> Result<(ViewDetections, usize), EvalError> {
    let mut refined = 0;
    let out = map_views(set, dataset, "refined", |depth, dets| {
        depth.refine_boxes(dets, settings, &mut refined)
    })?;
    Ok((out, refined))
}

#[cfg(test)]
mod tests {
    use super::*;
    use motdetr_geometry::NO_RETURN;

    /// A 40 x 30 camera at the origin looking down +z at a flat wall 1 m away, with a
    /// 10 x 10 pixel disc 0.2 m in front of it (a "fruit" at 0.8 m) in the middle.
    fn scene() -> ViewDepth {
        let (w, h) = (40usize, 30usize);
        let mut points = Vec::with_capacity(w * h);
        for r in 0..h {
            for c in 0..w {
                let (dx, dy) = (c as f64 - 19.5, r as f64 - 14.5);
                let z = if dx * dx + dy * dy <= 25.0 { 0.8 } else { 1.0 };
                points.push([(dx * z / 100.0) as f32, (dy * z / 100.0) as f32, z as f32]);
            }
        }
        // One hole, which every rule must skip.
        points[15 * w + 20] = NO_RETURN;
        ViewDepth {
            cloud: OrganisedCloud::new(w, h, points).unwrap(),
            camera: Point3::origin(),
            fx: 100.0,
        }
    }

    fn det(bbox: [f64; 4]) -> ViewDetection {
        ViewDetection {
            bbox,
            score: 0.7,
            embedding: vec![1.0],
            position: Some([9.0, 9.0, 9.0]),
        }
    }

    #[test]
    fn surface_rules_give_the_fruits_surface_and_count() {
        let depth = scene();
        let mut counts = LocateCounts::default();
        // The fruit's box, and a box that lies outside the image (no point: no position).
        let dets = [det([15.0, 10.0, 10.0, 10.0]), det([100.0, 100.0, 5.0, 5.0])];
        let out = depth.locate(
            &dets,
            Locator::Surface(PositionReducer::Median),
            &mut counts,
        );
        let p = out[0].position.unwrap();
        assert!((p[2] - 0.8).abs() < 1e-6, "{p:?}");
        assert_eq!(out[1].position, None);
        assert_eq!(
            counts,
            LocateCounts {
                detections: 2,
                located: 1,
                spheres: 0
            }
        );
        // Box, score and embedding are copied.
        assert_eq!((out[0].bbox, out[0].score), (dets[0].bbox, dets[0].score));
        // A box whose central half is a fifth wall: the mean is pulled back towards the
        // wall, the median stays on the fruit while most points are on it.
        let loose = [det([10.0, 5.0, 20.0, 20.0])];
        let z = |reducer| {
            let out = depth.locate(&loose, Locator::Surface(reducer), &mut Default::default());
            out[0].position.unwrap()[2]
        };
        assert!((z(PositionReducer::Median) - 0.8).abs() < 1e-6);
        let mean = z(PositionReducer::Mean);
        assert!(mean > 0.82, "{mean}");
    }

    #[test]
    fn sphere_falls_back_to_the_median_moved_to_the_centre() {
        // A flat disc is no sphere: the fallback moves the median one box radius back.
        let depth = scene();
        let mut counts = LocateCounts::default();
        let out = depth.locate(
            &[det([15.0, 10.0, 10.0, 10.0])],
            Locator::Sphere(SphereFit::default()),
            &mut counts,
        );
        let p = out[0].position.unwrap();
        // Half the box's larger side at 0.8 m and fx 100: 0.04 m further along the ray.
        assert!(p[2] > 0.8 + 0.03 && p[2] < 0.8 + 0.05, "{p:?}");
        assert_eq!(counts.spheres, 0);
    }

    #[test]
    fn refine_boxes_tightens_a_grown_box_and_keeps_what_it_cannot_refine() {
        let depth = scene();
        let mut refined = 0;
        let grown = det([12.0, 7.0, 16.0, 16.0]);
        let outside = det([100.0, 100.0, 5.0, 5.0]);
        let out = depth.refine_boxes(
            &[grown.clone(), outside.clone()],
            &DepthBoxRefine::default(),
            &mut refined,
        );
        assert_eq!(refined, 1);
        let b = out[0].bbox;
        assert!(b[2] < 16.0 && b[3] < 16.0, "{b:?}");
        assert_eq!(out[0].position, grown.position, "positions are copied");
        assert_eq!(out[1], outside);
    }
}
