//! Ground truth of one training image, in the network's output conventions.

use std::sync::Arc;

use motdetr_geometry::BoxCxcywh;

use crate::error::ModelError;

/// Objects of one image.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageTargets {
    /// Boxes as normalised `(cx, cy, w, h)` (fractions of the image width and height).
    pub boxes: Vec<BoxCxcywh>,
    /// Class of each box in `0..num_classes` (background is not a target class).
    pub classes: Vec<usize>,
    /// Training identity of each box in `0..num_ids` (the `(sequence, track_id)` pair's
    /// index); `None` leaves the box out of the ID loss.
    pub ids: Vec<Option<usize>>,
    /// With the ID loss restricted to a box's own sequence
    /// ([`crate::loss::LossConfig::id_within_sequence`]): the identities of this image's
    /// sequence, ascending, over which its boxes' ID softmax runs (the batcher fills it
    /// from [`crate::input::IdGroups`]). `None`: all identities (the reference's).
    pub id_classes: Option<Arc<Vec<usize>>>,
}

impl ImageTargets {
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Rejects what would make the loss NaN or index out of range.
    pub fn validate(
        &self,
        image: usize,
        num_classes: usize,
        num_ids: usize,
    ) -> Result<(), ModelError> {
        let err = |index, message: String| {
            Err(ModelError::Target {
                image,
                index,
                message,
            })
        };
        if self.classes.len() != self.boxes.len() || self.ids.len() != self.boxes.len() {
            return err(
                0,
                format!(
                    "{} boxes, {} classes and {} ids: one of each per object",
                    self.boxes.len(),
                    self.classes.len(),
                    self.ids.len()
                ),
            );
        }
        if let Some(classes) = &self.id_classes
            && (classes.windows(2).any(|w| w[0] >= w[1])
                || classes.last().is_some_and(|&c| c >= num_ids))
        {
            return err(
                0,
                format!("id_classes must be ascending, distinct and < num_ids {num_ids}"),
            );
        }
        for (i, b) in self.boxes.iter().enumerate() {
            let v = [b.cx, b.cy, b.w, b.h];
            if v.iter().any(|x| !x.is_finite()) || b.w <= 0.0 || b.h <= 0.0 {
                return err(i, format!("box {b:?} must be finite with positive size"));
            }
            if self.classes[i] >= num_classes {
                return err(
                    i,
                    format!("class {} >= num_classes {num_classes}", self.classes[i]),
                );
            }
            if let Some(id) = self.ids[i]
                && id >= num_ids
            {
                return err(i, format!("identity {id} >= num_ids {num_ids}"));
            }
            if let (Some(id), Some(classes)) = (self.ids[i], &self.id_classes)
                && classes.binary_search(&id).is_err()
            {
                return err(
                    i,
                    format!("identity {id} is not among the image's id_classes"),
                );
            }
        }
        Ok(())
    }
}
