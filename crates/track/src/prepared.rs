//! One frame's detections, validated and laid out for the cost computation.
//!
//! Validation happens here, before a tracker changes anything, so a refused frame
//! leaves the tracker as it was. The buffers are reused from frame to frame.

use crate::detection::Detection;
use crate::embedding::{EmbeddingProblem, normalise_into};
use crate::error::TrackError;
use crate::tracker::{Needs, Requirement};
use nalgebra::Vector3;

/// Validated detections of one frame.
#[derive(Debug, Default, Clone)]
pub struct PreparedFrame {
    /// Embedding length `D` (0 while no embedding was seen).
    dim: usize,
    /// Unit embeddings, shape `[N, D]` row-major; rows without an embedding are zeros.
    embeddings: Vec<f32>,
    has_embedding: Vec<bool>,
    /// `[N]` 3D positions.
    positions: Vec<Option<Vector3<f64>>>,
}

impl PreparedFrame {
    /// Validates `detections` against `needs` and fills the buffers.
    ///
    /// `dim` is the tracker's embedding length: `None` until the first embedding,
    /// then fixed. It is only written when the whole frame is valid.
    pub fn prepare(
        &mut self,
        tracker: &'static str,
        frame: u32,
        detections: &[Detection],
        needs: Needs,
        dim: &mut Option<usize>,
    ) -> Result<(), TrackError> {
        let n = detections.len();
        self.has_embedding.clear();
        self.positions.clear();
        self.embeddings.clear();
        let mut frame_dim = *dim;
        for (index, d) in detections.iter().enumerate() {
            if !d.bbox.is_valid() {
                return Err(TrackError::InvalidBox {
                    frame,
                    index,
                    bbox: d.bbox,
                });
            }
            if !d.score.is_finite() {
                return Err(TrackError::InvalidScore {
                    frame,
                    index,
                    score: d.score,
                });
            }
            if needs.position != Requirement::Unused
                && let Some(p) = d.position
                && !p.iter().all(|v| v.is_finite())
            {
                return Err(TrackError::NonFinitePosition {
                    frame,
                    index,
                    x: p.x,
                    y: p.y,
                    z: p.z,
                });
            }
            if needs.embedding != Requirement::Unused {
                match &d.embedding {
                    None if needs.embedding == Requirement::Required => {
                        return Err(TrackError::MissingEmbedding {
                            tracker,
                            frame,
                            index,
                        });
                    }
                    None => {}
                    Some(e) => match frame_dim {
                        Some(expected) if expected != e.len() => {
                            return Err(TrackError::EmbeddingLength {
                                frame,
                                index,
                                got: e.len(),
                                expected,
                            });
                        }
                        Some(_) => {}
                        None => frame_dim = Some(e.len()),
                    },
                }
            }
        }
        // Second pass, everything valid except the embeddings' values.
        let width = frame_dim.unwrap_or(0);
        self.embeddings.resize(n * width, 0.0);
        for (index, d) in detections.iter().enumerate() {
            self.positions
                .push(if needs.position == Requirement::Unused {
                    None
                } else {
                    d.position
                });
            let embedding = match (&d.embedding, needs.embedding) {
                (Some(e), Requirement::Required | Requirement::UsedIfPresent) => Some(e),
                _ => None,
            };
            if let Some(e) = embedding {
                let out = &mut self.embeddings[index * width..(index + 1) * width];
                normalise_into(e, out).map_err(|p| match p {
                    EmbeddingProblem::NonFinite { entry, value } => {
                        TrackError::NonFiniteEmbedding {
                            frame,
                            index,
                            entry,
                            value,
                        }
                    }
                    EmbeddingProblem::ZeroNorm => TrackError::ZeroEmbedding { frame, index },
                })?;
            }
            self.has_embedding.push(embedding.is_some());
        }
        self.dim = width;
        *dim = frame_dim;
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Unit embedding of detection `i`, shape `[D]`.
    pub fn embedding(&self, i: usize) -> Option<&[f32]> {
        self.has_embedding[i].then(|| &self.embeddings[i * self.dim..(i + 1) * self.dim])
    }

    /// Whether detection `i` has an embedding.
    pub fn has_embedding(&self, i: usize) -> bool {
        self.has_embedding[i]
    }

    /// All unit embeddings, row-major `[N, D]` (zero rows where there is none).
    pub fn embedding_matrix(&self) -> &[f32] {
        &self.embeddings
    }

    pub fn position(&self, i: usize) -> Option<&Vector3<f64>> {
        self.positions[i].as_ref()
    }

    /// Elements held by the reusable buffers.
    pub fn capacity(&self) -> usize {
        self.embeddings.capacity() + self.has_embedding.capacity() + self.positions.capacity()
    }
}
