//! One dataset view turned into the network's inputs: RGB in `[0, 1]` and the normalised
//! XYZ image, both `HWC` f32, plus the boxes and training identities of its tomatoes.

use std::collections::BTreeMap;
use std::sync::Arc;

use motdetr_data::{Dataset, RgbImage, ViewRecord, WorldFrame};
use motdetr_geometry::{BoxXywh, CameraPose, OrganisedCloud, PoseNoise, WorkspaceLimits};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::ModelError;

/// How a view's point cloud becomes the XYZ image. Each dataset has its own: the limits of
/// its world frame, as its `dataset.json` records them ([`Self::of_dataset`]); a training
/// run saves each source's, and inference normalises a dataset's views by that dataset's
/// limits, exactly as training did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InputNormalisation {
    /// Workspace limits of the world frame of the data (synthetic plant frame or the real
    /// robot-base frame).
    pub limits: WorkspaceLimits,
}

impl InputNormalisation {
    /// The normalisation of a frame: its limits.
    pub fn of_frame(frame: &WorldFrame) -> Self {
        Self {
            limits: frame.limits,
        }
    }

    /// The normalisation of `dataset`'s views: the limits its `dataset.json` records, or
    /// `fallback` for a dataset written before datasets recorded their frame (the second
    /// value is then `false`, for the caller to say so).
    pub fn of_dataset(dataset: &Dataset, fallback: InputNormalisation) -> (Self, bool) {
        match dataset.world_frame() {
            Some(frame) => (Self::of_frame(frame), true),
            None => (fallback, false),
        }
    }
}

impl Default for InputNormalisation {
    fn default() -> Self {
        Self {
            limits: WorkspaceLimits::SYNTHETIC_PLANT,
        }
    }
}

/// RGB bytes -> `HWC` f32 in `[0, 1]` (the network takes no mean/std normalisation).
pub fn rgb_to_f32(rgb: &RgbImage) -> Vec<f32> {
    rgb.data.iter().map(|&v| v as f32 / 255.0).collect()
}

/// The inputs of one view at its native resolution, for inference.
#[derive(Debug, Clone)]
pub struct NetworkInput {
    pub width: usize,
    pub height: usize,
    /// `HWC` RGB in `[0, 1]`.
    pub rgb: Vec<f32>,
    /// `HWC` normalised XYZ; `None` when not asked for.
    pub xyz: Option<Vec<f32>>,
    /// The world-frame cloud (for the 3D position of detections); `None` without depth.
    pub cloud_world: Option<OrganisedCloud>,
}

impl NetworkInput {
    /// Builds the inputs of `view`. With `need_xyz`, a view without depth or cloud is an
    /// error naming the view. `pose_noise` perturbs the camera pose before the cloud is
    /// moved to the world frame (the paper's test-time pose-noise experiment); the noisy
    /// cloud is also the one returned for 3D positions, as on a robot with a wrong pose.
    pub fn from_view<R: Rng + ?Sized>(
        view: &ViewRecord,
        normalisation: &InputNormalisation,
        need_xyz: bool,
        pose_noise: &PoseNoise,
        rng: &mut R,
    ) -> Result<Self, ModelError> {
        let (width, height) = (view.rgb.width as usize, view.rgb.height as usize);
        let rgb = rgb_to_f32(&view.rgb);
        let pose = pose_noise
            .apply(&view.pose, rng)
            .map_err(|e| ModelError::Input {
                what: format!("view `{}`", view.name),
                message: e.to_string(),
            })?;
        let cloud_world = view.cloud_camera().map(|c| c.to_world(&pose));
        let xyz = match (&cloud_world, need_xyz) {
            (Some(c), true) => {
                check_cloud_size(c, width, height, &view.name)?;
                Some(normalisation.limits.normalise_hwc(c))
            }
            (None, true) => {
                return Err(ModelError::Input {
                    what: format!("view `{}`", view.name),
                    message: "the 3D model needs a depth map or point cloud, the view has neither"
                        .into(),
                });
            }
            (_, false) => None,
        };
        Ok(Self {
            width,
            height,
            rgb,
            xyz,
            cloud_world,
        })
    }
}

fn check_cloud_size(
    cloud: &OrganisedCloud,
    width: usize,
    height: usize,
    name: &str,
) -> Result<(), ModelError> {
    if (cloud.width(), cloud.height()) != (width, height) {
        return Err(ModelError::Input {
            what: format!("view `{name}`"),
            message: format!(
                "cloud is {}x{}, the image {width}x{height}",
                cloud.width(),
                cloud.height()
            ),
        });
    }
    Ok(())
}

/// Training identities: every `(source, seq, track_id)` of the training views gets an
/// index of the ID classifier (the reference code's classes are the training set's
/// `(sequence, track_id)` pairs; `source` keeps two datasets' ids apart).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Identities {
    index: BTreeMap<String, usize>,
}

impl Identities {
    fn key(source: &str, seq: &str, track_id: i64) -> String {
        format!("{source}/{seq}/{track_id}")
    }

    /// Index of the identity, allocating a new one.
    pub fn intern(&mut self, source: &str, seq: &str, track_id: i64) -> usize {
        let n = self.index.len();
        *self
            .index
            .entry(Self::key(source, seq, track_id))
            .or_insert(n)
    }

    /// Index of a known identity.
    pub fn get(&self, source: &str, seq: &str, track_id: i64) -> Option<usize> {
        self.index.get(&Self::key(source, seq, track_id)).copied()
    }

    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The identities of each `(source, seq)`, for the ID loss restricted to a box's own
    /// sequence ([`crate::loss::LossConfig::id_within_sequence`]).
    pub fn groups(&self) -> IdGroups {
        let mut group_index: BTreeMap<&str, usize> = BTreeMap::new();
        let mut group_of = vec![0; self.index.len()];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for (key, &id) in &self.index {
            // keys are `source/seq/track_id` and a track id has no '/'
            let seq = key.rsplit_once('/').map_or(key.as_str(), |(s, _)| s);
            let next = group_index.len();
            let g = *group_index.entry(seq).or_insert(next);
            if g == members.len() {
                members.push(Vec::new());
            }
            group_of[id] = g;
            members[g].push(id);
        }
        IdGroups {
            group_of,
            members: members
                .into_iter()
                .map(|mut m| {
                    m.sort_unstable();
                    Arc::new(m)
                })
                .collect(),
        }
    }
}

/// Identities grouped by sequence (see [`Identities::groups`]).
#[derive(Debug, Clone, PartialEq)]
pub struct IdGroups {
    /// Group of each identity index.
    pub group_of: Vec<usize>,
    /// Identity indices of each group, ascending (shared by every image of the group).
    pub members: Vec<Arc<Vec<usize>>>,
}

impl IdGroups {
    /// The identities of `id`'s sequence; `None` for an index outside the table.
    pub fn classes_of(&self, id: usize) -> Option<&Arc<Vec<usize>>> {
        self.group_of.get(id).map(|&g| &self.members[g])
    }
}

/// A decoded view kept in memory for training: what augmentation needs, nothing more.
#[derive(Debug, Clone)]
pub struct TrainingView {
    pub name: String,
    pub width: usize,
    pub height: usize,
    /// `HWC` RGB in `[0, 1]`.
    pub rgb: Vec<f32>,
    /// Camera-frame cloud (kept in the camera frame so that pose noise can be applied per
    /// sample before the world transform); `None` for a 2D-only training set.
    pub cloud_camera: Option<OrganisedCloud>,
    pub pose: CameraPose,
    /// How its cloud becomes the XYZ image: its own dataset's limits.
    pub normalisation: InputNormalisation,
    /// Pixel boxes (top-left, size).
    pub boxes: Vec<BoxXywh>,
    /// Identity index per box (`None`: not in the ID loss, e.g. validation views).
    pub ids: Vec<Option<usize>>,
}

/// Where identities come from while loading.
pub enum IdentityMode<'a> {
    /// Training views: new identities are allocated.
    Allocate(&'a mut Identities),
    /// Validation views: no ID loss.
    Ignore,
}

/// Loads the views `indices` of `dataset` (in that order), `source` naming the dataset in
/// identity keys, each to be normalised by `normalisation` (the dataset's own,
/// [`InputNormalisation::of_dataset`]). With `need_xyz`, each view must have a depth map or
/// a point cloud.
pub fn load_training_views(
    dataset: &Dataset,
    indices: &[usize],
    source: &str,
    need_xyz: bool,
    normalisation: InputNormalisation,
    mut ids: IdentityMode<'_>,
) -> Result<Vec<TrainingView>, ModelError> {
    use rayon::prelude::*;
    // Decoding PNG/PCD is the slow part and independent per view; identities are allocated
    // afterwards in view order so that they do not depend on thread timing.
    let records: Vec<ViewRecord> = indices
        .par_iter()
        .map(|&i| dataset.view(i))
        .collect::<Result<_, _>>()?;
    let mut views = Vec::with_capacity(records.len());
    for view in records {
        let (width, height) = (view.rgb.width as usize, view.rgb.height as usize);
        let cloud_camera = if need_xyz {
            let c = view.cloud_camera().ok_or_else(|| ModelError::Input {
                what: format!("{}: view `{}`", dataset.dir().display(), view.name),
                message: "the 3D model needs a depth map or point cloud, the view has neither"
                    .into(),
            })?;
            check_cloud_size(&c, width, height, &view.name)?;
            Some(c)
        } else {
            None
        };
        let mut boxes = Vec::with_capacity(view.annotations.len());
        let mut box_ids = Vec::with_capacity(view.annotations.len());
        for a in &view.annotations {
            let b = a.bbox;
            if !(b.w > 0.0 && b.h > 0.0 && b.x.is_finite() && b.y.is_finite()) {
                return Err(ModelError::Input {
                    what: format!("{}: view `{}`", dataset.dir().display(), view.name),
                    message: format!("annotation of track {} has box {b:?}", a.track_id),
                });
            }
            let seq = a
                .seq
                .as_ref()
                .map(|s| s.to_string())
                .or_else(|| view.seq.as_ref().map(|s| s.to_string()))
                .unwrap_or_else(|| view.plant.clone());
            boxes.push(b);
            box_ids.push(match &mut ids {
                IdentityMode::Allocate(table) => Some(table.intern(source, &seq, a.track_id)),
                IdentityMode::Ignore => None,
            });
        }
        views.push(TrainingView {
            name: view.name.clone(),
            width,
            height,
            rgb: rgb_to_f32(&view.rgb),
            cloud_camera,
            pose: view.pose,
            normalisation,
            boxes,
            ids: box_ids,
        });
    }
    Ok(views)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Groups are `(source, seq)`; a sequence name may hold '/' and the same track id in
    /// two sequences or sources is two identities in two groups.
    #[test]
    fn identity_groups_are_the_sequences() {
        let mut ids = Identities::default();
        let a1 = ids.intern("synthetic", "plant_000", 1);
        let b1 = ids.intern("synthetic", "plant_001", 1);
        let a2 = ids.intern("synthetic", "plant_000", 12);
        let r1 = ids.intern("real", "plant_000", 1);
        let s1 = ids.intern("real", "row/plant_7", 3);
        let g = ids.groups();
        assert_eq!(g.group_of.len(), 5);
        assert_eq!(**g.classes_of(a1).unwrap(), vec![a1, a2]);
        assert_eq!(g.classes_of(a1), g.classes_of(a2));
        assert_eq!(**g.classes_of(b1).unwrap(), vec![b1]);
        assert_eq!(**g.classes_of(r1).unwrap(), vec![r1]);
        assert_eq!(**g.classes_of(s1).unwrap(), vec![s1]);
        assert_eq!(g.members.len(), 4);
        assert!(g.classes_of(5).is_none());
    }
}
