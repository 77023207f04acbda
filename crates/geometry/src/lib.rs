//! Geometry for MOT-DETR: the bottom layer of the workspace.
//!
//! * [`boxes`]: axis-aligned 2D boxes in the three conventions the project meets
//!   (MOTChallenge/COCO `xywh`, `xyxy`, DETR's normalised `cxcywh`), IoU, GIoU, NMS.
//! * [`assignment`]: the exact linear assignment solver shared by the metrics
//!   (HOTA/CLEAR/Identity matching), the tracker and the model's Hungarian matcher.
//! * [`camera`]: pinhole intrinsics (OpenCV conventions), projection, the L515 preset.
//! * [`pose`]: camera -> world SE(3) poses, look-at, PCD `VIEWPOINT` form.
//! * [`cloud`]: organised point clouds (one point per pixel, NaN = no return) from depth maps.
//! * [`normalise`]: the authors' workspace normalisation of a cloud to the network's XYZ image.
//! * [`noise`]: camera-pose noise (the paper's 6-DoF Gaussian, the code's uniform translation).
//! * [`position`]: the 3D position of a detection from the cloud inside its box.
//! * [`depth_box`]: a detection's box tightened to the fruit the depth shows inside it.
//!
//! Nothing here depends on Burn, so any crate can use it.

pub mod assignment;
pub mod boxes;
pub mod camera;
pub mod cloud;
pub mod depth_box;
pub mod noise;
pub mod normalise;
pub mod pose;
pub mod position;
pub mod sphere;

pub use assignment::{AssignmentError, linear_sum_assignment};
pub use boxes::{BoxCxcywh, BoxXywh, BoxXyxy, giou_xyxy, iou_xywh, iou_xyxy, nms};
pub use camera::{CameraError, Intrinsics};
pub use cloud::{CloudError, NO_RETURN, OrganisedCloud, is_valid_point};
pub use depth_box::{DepthBoxRefine, depth_refined_box};
pub use noise::{NoiseError, PoseNoise, sample_gaussian_6dof, sample_uniform_translation};
pub use normalise::{LimitsError, WorkspaceLimits, normalise_value};
pub use pose::{CameraPose, PoseError};
pub use position::{
    PositionReducer, box_region, central_region, detection_position, towards_centre,
};
pub use sphere::{Sphere, SphereFit, detection_sphere, fit_sphere, sphere_through};
