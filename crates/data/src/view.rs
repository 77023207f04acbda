//! One viewpoint of a plant, in memory: what [`crate::DatasetWriter::add_view`] takes and
//! [`crate::Dataset::view`] gives back.

use crate::coco::{CocoAnnotation, SeqId, TOMATO_CATEGORY_ID};
use motdetr_geometry::{BoxXywh, CameraPose, Intrinsics, OrganisedCloud};
use serde::{Deserialize, Serialize};

/// The data split of a view (Table 1 of the paper: train and val share plants, test plants
/// are never seen in training).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "train" => Ok(Split::Train),
            "val" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            _ => Err(format!("unknown split `{s}` (expected train, val or test)")),
        }
    }
}

/// How a viewpoint was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CaptureKind {
    /// On a robot-like path: the real data's 2-DoF planar motion in front of the plant at a
    /// fixed distance (Real-Sort / Real-Random draw from these).
    RobotPath,
    /// The synthetic data's random 5-DoF viewpoints: position in a cylinder around the
    /// stem, looking at a random point near the stem (Synthetic-Random draws from these).
    #[serde(rename = "random_5dof")]
    Random5Dof,
}

/// An 8-bit RGB image, `height x width x 3`, row-major (`data[(row * width + col) * 3 + c]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    /// Errors (as a message) when `data.len() != width * height * 3`.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, String> {
        let want = width as usize * height as usize * 3;
        if data.len() != want {
            return Err(format!(
                "RGB data has {} bytes, expected {width} x {height} x 3 = {want}",
                data.len()
            ));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }
    /// A black image.
    pub fn black(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }
    /// `[r, g, b]` of pixel `(col, row)`.
    pub fn pixel(&self, col: u32, row: u32) -> [u8; 3] {
        let i = (row as usize * self.width as usize + col as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

/// A z-depth map in metres, `height x width`, row-major; NaN, infinite or `<= 0` = no return.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub metres: Vec<f32>,
}

impl DepthMap {
    pub fn new(width: u32, height: u32, metres: Vec<f32>) -> Result<Self, String> {
        let want = width as usize * height as usize;
        if metres.len() != want {
            return Err(format!(
                "depth map has {} values, expected {width} x {height} = {want}",
                metres.len()
            ));
        }
        Ok(Self {
            width,
            height,
            metres,
        })
    }
    /// The z of a camera-frame cloud (NaN where it has no point).
    pub fn from_cloud(cloud: &OrganisedCloud) -> Self {
        Self {
            width: cloud.width() as u32,
            height: cloud.height() as u32,
            metres: cloud.to_depth(),
        }
    }
    /// True when the pixel value is a return.
    pub fn is_return(d: f32) -> bool {
        d.is_finite() && d > 0.0
    }
}

/// One annotated tomato in a view.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewAnnotation {
    /// Identity of the tomato, unique within its plant (or within `seq` when given).
    pub track_id: i64,
    /// Box in pixels, pixel-edge convention (`camera.rs` of the geometry crate).
    pub bbox: BoxXywh,
    /// 1 = tomato.
    pub category_id: u32,
    /// Identity namespace written as the annotation's `seq`; `None` = the view's plant.
    pub seq: Option<SeqId>,
    /// Box area unless given (e.g. the visible mask's pixel count).
    pub area: Option<f64>,
    pub visible_fraction: Option<f64>,
    /// Fruit centre, world frame, metres.
    pub center_3d: Option<[f64; 3]>,
    /// Fruit radius, metres.
    pub radius: Option<f64>,
}

impl From<&CocoAnnotation> for ViewAnnotation {
    /// A COCO annotation of a dataset's file as the view's annotation (its `seq` kept).
    fn from(a: &CocoAnnotation) -> Self {
        Self {
            track_id: a.track_id,
            bbox: a.bbox_xywh(),
            category_id: a.category_id,
            seq: Some(a.seq.clone()),
            area: Some(a.area),
            visible_fraction: a.visible_fraction,
            center_3d: a.center_3d,
            radius: a.radius,
        }
    }
}

impl ViewAnnotation {
    /// A tomato with identity `track_id` and box `bbox`; the optional fields empty.
    pub fn tomato(track_id: i64, bbox: BoxXywh) -> Self {
        Self {
            track_id,
            bbox,
            category_id: TOMATO_CATEGORY_ID,
            seq: None,
            area: None,
            visible_fraction: None,
            center_3d: None,
            radius: None,
        }
    }
}

/// Everything about one viewpoint.
///
/// Frames: `cloud` is in the **camera** frame (OpenCV axes), `pose` maps it to the world
/// (`OrganisedCloud::to_world`), `center_3d` of the annotations is in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewRecord {
    /// Unique within the dataset; becomes the file stem. Letters, digits, `_`, `-`, `.`.
    pub name: String,
    /// Plant name (splits are by plant).
    pub plant: String,
    pub split: Split,
    /// Capture sequence (e.g. `"plant07_d40"` for one robot path); `None` = not in one.
    pub seq: Option<SeqId>,
    /// Position in the capture sequence (0-based).
    pub frame: Option<u32>,
    pub capture: Option<CaptureKind>,
    pub intrinsics: Intrinsics,
    /// Camera -> world.
    pub pose: CameraPose,
    /// `intrinsics.height() x intrinsics.width() x 3`.
    pub rgb: RgbImage,
    /// Z-depth, metres; `None` when only the cloud is known (the depth PNG is then made
    /// from the cloud's z).
    pub depth: Option<DepthMap>,
    /// Organised cloud in the camera frame; `None` = back-projected from `depth` when a
    /// PCD is written.
    pub cloud: Option<OrganisedCloud>,
    pub annotations: Vec<ViewAnnotation>,
}

impl ViewRecord {
    /// The camera-frame cloud: `cloud` if present, else back-projected from `depth`.
    /// `None` without either (or when the depth size does not match the intrinsics).
    pub fn cloud_camera(&self) -> Option<OrganisedCloud> {
        if let Some(c) = &self.cloud {
            return Some(c.clone());
        }
        let d = self.depth.as_ref()?;
        OrganisedCloud::from_depth(&d.metres, &self.intrinsics).ok()
    }

    /// The world-frame cloud (`pose` applied), what the network's XYZ image is made from.
    pub fn cloud_world(&self) -> Option<OrganisedCloud> {
        Some(self.cloud_camera()?.to_world(&self.pose))
    }

    /// The depth map: `depth` if present, else the z of `cloud`.
    pub fn depth_map(&self) -> Option<DepthMap> {
        if let Some(d) = &self.depth {
            return Some(d.clone());
        }
        Some(DepthMap::from_cloud(self.cloud.as_ref()?))
    }
}
