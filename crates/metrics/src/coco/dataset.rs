//! The in-memory COCO ground truth and results list, validated on construction.

use std::collections::{HashMap, HashSet};

use motdetr_geometry::BoxXywh;

use crate::error::MetricsError;

/// The name that values built in code carry in error messages.
pub(crate) const IN_MEMORY: &str = "<in-memory>";

/// A COCO `images` entry; evaluation needs only the id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CocoImage {
    pub id: i64,
}

/// A COCO `categories` entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CocoCategory {
    pub id: i64,
    pub name: String,
}

/// A COCO ground-truth `annotations` entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CocoAnnotation {
    /// Unique within the file. Note pycocotools' quirk, kept here: a detection
    /// matched to a ground truth with id 0 counts as unmatched.
    pub id: i64,
    pub image_id: i64,
    pub category_id: i64,
    /// `[x, y, w, h]` in pixels, top-left corner.
    pub bbox: BoxXywh,
    /// What the area ranges (small/medium/large) test; COCO files store the
    /// segmentation's area here, box-only data `w * h`.
    pub area: f64,
    /// Crowd regions are never counted as misses and may absorb any number of
    /// detections; their IoU is intersection over the detection's area.
    pub iscrowd: bool,
}

impl CocoAnnotation {
    /// A non-crowd annotation whose `area` is the box's `w * h`.
    pub fn new(id: i64, image_id: i64, category_id: i64, bbox: BoxXywh) -> Self {
        Self {
            id,
            image_id,
            category_id,
            bbox,
            area: bbox.w * bbox.h,
            iscrowd: false,
        }
    }
}

/// One entry of a COCO results list.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CocoDetection {
    pub image_id: i64,
    pub category_id: i64,
    /// `[x, y, w, h]` in pixels; its area `w * h` is what the area ranges test.
    pub bbox: BoxXywh,
    pub score: f64,
}

/// Validated COCO ground truth.
///
/// Invariants (each violation is an error at construction): annotation ids are
/// unique; every annotation's `image_id` and `category_id` are listed in the
/// images and categories; boxes and areas are finite with `w, h, area >= 0`.
/// Images or categories listed twice count once (pycocotools keys them by id).
#[derive(Debug, Clone)]
pub struct CocoGt {
    name: String,
    /// Sorted, unique: pycocotools evaluates `sorted(getImgIds())`.
    image_ids: Vec<i64>,
    /// Sorted by id, unique (the last entry of a repeated id wins, as in pycocotools' dict).
    categories: Vec<CocoCategory>,
    /// File order: it decides the order of ground truths within an image, which
    /// decides ties in the matching.
    annotations: Vec<CocoAnnotation>,
    image_index: HashMap<i64, usize>,
    category_index: HashMap<i64, usize>,
}

impl CocoGt {
    /// Ground truth built in code. Errors name the offending index, e.g.
    /// `annotations[3].bbox`.
    pub fn new(
        images: Vec<CocoImage>,
        categories: Vec<CocoCategory>,
        annotations: Vec<CocoAnnotation>,
    ) -> Result<Self, MetricsError> {
        Self::with_name(IN_MEMORY, images, categories, annotations)
    }

    /// [`CocoGt::new`] with `name` (a file name or label) in error messages.
    pub fn with_name(
        name: &str,
        images: Vec<CocoImage>,
        categories: Vec<CocoCategory>,
        annotations: Vec<CocoAnnotation>,
    ) -> Result<Self, MetricsError> {
        let field_err = |field: String, message: String| MetricsError::CocoField {
            source_name: name.to_string(),
            field,
            message,
        };
        let mut image_ids: Vec<i64> = images.iter().map(|i| i.id).collect();
        image_ids.sort_unstable();
        image_ids.dedup();
        let mut by_id: HashMap<i64, CocoCategory> = HashMap::new();
        for c in categories {
            by_id.insert(c.id, c);
        }
        let mut categories: Vec<CocoCategory> = by_id.into_values().collect();
        categories.sort_by_key(|c| c.id);
        let image_index: HashMap<i64, usize> = image_ids
            .iter()
            .enumerate()
            .map(|(i, &id)| (id, i))
            .collect();
        let category_index: HashMap<i64, usize> = categories
            .iter()
            .enumerate()
            .map(|(i, c)| (c.id, i))
            .collect();

        let mut first_of_id: HashMap<i64, usize> = HashMap::with_capacity(annotations.len());
        for (i, a) in annotations.iter().enumerate() {
            if let Some(first) = first_of_id.insert(a.id, i) {
                return Err(field_err(
                    format!("annotations[{i}].id"),
                    format!(
                        "annotation id {} is already used by annotations[{first}]",
                        a.id
                    ),
                ));
            }
            check_box(a.bbox).map_err(|m| field_err(format!("annotations[{i}].bbox"), m))?;
            if !(a.area.is_finite() && a.area >= 0.0) {
                return Err(field_err(
                    format!("annotations[{i}].area"),
                    format!("area {} must be finite and >= 0", a.area),
                ));
            }
            if !image_index.contains_key(&a.image_id) {
                return Err(field_err(
                    format!("annotations[{i}].image_id"),
                    format!("image_id {} is not listed in images", a.image_id),
                ));
            }
            if !category_index.contains_key(&a.category_id) {
                return Err(field_err(
                    format!("annotations[{i}].category_id"),
                    format!("category_id {} is not listed in categories", a.category_id),
                ));
            }
        }
        Ok(Self {
            name: name.to_string(),
            image_ids,
            categories,
            annotations,
            image_index,
            category_index,
        })
    }

    /// The file name or label used in error messages.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Image ids, sorted and unique.
    pub fn image_ids(&self) -> &[i64] {
        &self.image_ids
    }
    /// Categories sorted by id, unique.
    pub fn categories(&self) -> &[CocoCategory] {
        &self.categories
    }
    /// Annotations in file order.
    pub fn annotations(&self) -> &[CocoAnnotation] {
        &self.annotations
    }
    /// Position of an image id in [`CocoGt::image_ids`].
    pub(crate) fn image_index(&self, image_id: i64) -> Option<usize> {
        self.image_index.get(&image_id).copied()
    }
    /// Position of a category id in [`CocoGt::categories`].
    pub(crate) fn category_index(&self, category_id: i64) -> Option<usize> {
        self.category_index.get(&category_id).copied()
    }
}

/// A validated COCO results list (finite boxes with `w, h >= 0`, finite scores),
/// in file order. Whether its images exist is checked against a ground truth
/// when evaluating. Detections of a category that the ground truth does not
/// list are skipped, as pycocotools does.
#[derive(Debug, Clone)]
pub struct CocoDets {
    name: String,
    detections: Vec<CocoDetection>,
}

impl CocoDets {
    /// A results list built in code. Errors name the offending index, e.g. `[4].score`.
    pub fn new(detections: Vec<CocoDetection>) -> Result<Self, MetricsError> {
        Self::with_name(IN_MEMORY, detections)
    }

    /// [`CocoDets::new`] with `name` (a file name or label) in error messages.
    pub fn with_name(name: &str, detections: Vec<CocoDetection>) -> Result<Self, MetricsError> {
        for (i, d) in detections.iter().enumerate() {
            let field_err = |field: &str, message: String| MetricsError::CocoField {
                source_name: name.to_string(),
                field: format!("[{i}].{field}"),
                message,
            };
            check_box(d.bbox).map_err(|m| field_err("bbox", m))?;
            if !d.score.is_finite() {
                return Err(field_err(
                    "score",
                    format!("score {} must be finite", d.score),
                ));
            }
        }
        Ok(Self {
            name: name.to_string(),
            detections,
        })
    }

    /// The file name or label used in error messages.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Detections in file order.
    pub fn detections(&self) -> &[CocoDetection] {
        &self.detections
    }
    pub fn len(&self) -> usize {
        self.detections.len()
    }
    pub fn is_empty(&self) -> bool {
        self.detections.is_empty()
    }

    /// pycocotools' `loadRes` assertion: every detection is on an image of `gt`.
    pub(crate) fn check_images(&self, gt: &CocoGt) -> Result<(), MetricsError> {
        let known: HashSet<i64> = gt.image_ids().iter().copied().collect();
        match self
            .detections
            .iter()
            .position(|d| !known.contains(&d.image_id))
        {
            None => Ok(()),
            Some(i) => Err(MetricsError::CocoUnknownImage {
                source_name: self.name.clone(),
                field: format!("[{i}].image_id"),
                image_id: self.detections[i].image_id,
                gt_name: gt.name().to_string(),
            }),
        }
    }
}

/// Finite coordinates and a size `>= 0` (a zero-size box overlaps nothing).
fn check_box(b: BoxXywh) -> Result<(), String> {
    let v = [b.x, b.y, b.w, b.h];
    if v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "[{}, {}, {}, {}] is not finite",
            b.x, b.y, b.w, b.h
        ));
    }
    if b.w < 0.0 || b.h < 0.0 {
        return Err(format!(
            "[{}, {}, {}, {}] has a negative width or height",
            b.x, b.y, b.w, b.h
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt_with(annotations: Vec<CocoAnnotation>) -> Result<CocoGt, MetricsError> {
        CocoGt::new(
            vec![CocoImage { id: 1 }, CocoImage { id: 2 }],
            vec![CocoCategory {
                id: 7,
                name: "tomato".into(),
            }],
            annotations,
        )
    }

    #[test]
    fn refuses_duplicate_ids_unknown_images_and_bad_boxes() {
        let b = BoxXywh::new(0.0, 0.0, 10.0, 10.0);
        let e = gt_with(vec![
            CocoAnnotation::new(1, 1, 7, b),
            CocoAnnotation::new(1, 2, 7, b),
        ])
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("annotations[1].id") && e.contains("annotations[0]"),
            "{e}"
        );
        let e = gt_with(vec![CocoAnnotation::new(1, 3, 7, b)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("annotations[0].image_id"), "{e}");
        let e = gt_with(vec![CocoAnnotation::new(1, 1, 8, b)])
            .unwrap_err()
            .to_string();
        assert!(e.contains("annotations[0].category_id"), "{e}");
        let neg = BoxXywh::new(0.0, 0.0, -1.0, 10.0);
        let e = gt_with(vec![CocoAnnotation::new(1, 1, 7, neg)])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("annotations[0].bbox") && e.contains("negative"),
            "{e}"
        );
        let nan = BoxXywh::new(f64::NAN, 0.0, 1.0, 10.0);
        assert!(gt_with(vec![CocoAnnotation::new(1, 1, 7, nan)]).is_err());
        let mut a = CocoAnnotation::new(1, 1, 7, b);
        a.area = -3.0;
        assert!(gt_with(vec![a]).is_err());
    }

    #[test]
    fn dets_refuse_nan_scores_and_negative_sizes() {
        let d = CocoDetection {
            image_id: 1,
            category_id: 7,
            bbox: BoxXywh::new(0.0, 0.0, 1.0, 1.0),
            score: f64::NAN,
        };
        let e = CocoDets::new(vec![d]).unwrap_err().to_string();
        assert!(e.contains("[0].score"), "{e}");
        let d = CocoDetection {
            bbox: BoxXywh::new(0.0, 0.0, 1.0, -1.0),
            score: 0.5,
            ..d
        };
        assert!(CocoDets::new(vec![d]).is_err());
    }

    #[test]
    fn unknown_image_in_results_names_index_and_id() {
        let gt = gt_with(vec![]).unwrap();
        let d = CocoDetection {
            image_id: 1,
            category_id: 7,
            bbox: BoxXywh::new(0.0, 0.0, 1.0, 1.0),
            score: 0.5,
        };
        let dets = CocoDets::new(vec![d, CocoDetection { image_id: 9, ..d }]).unwrap();
        let e = dets.check_images(&gt).unwrap_err().to_string();
        assert!(
            e.contains("[1].image_id") && e.contains("image_id 9"),
            "{e}"
        );
    }
}
