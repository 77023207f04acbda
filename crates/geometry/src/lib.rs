//! Geometry for MOT-DETR: the bottom layer of the workspace.
//!
//! * [`boxes`]: axis-aligned 2D boxes in the three conventions the project meets
//!   (MOTChallenge/COCO `xywh`, `xyxy`, DETR's normalised `cxcywh`), IoU, GIoU, NMS.
//! * [`assignment`]: the exact linear assignment solver shared by the metrics
//!   (HOTA/CLEAR/Identity matching), the tracker and the model's Hungarian matcher.
//!
//! Nothing here depends on Burn, so any crate can use it.

pub mod assignment;
pub mod boxes;

pub use assignment::{AssignmentError, linear_sum_assignment};
pub use boxes::{BoxCxcywh, BoxXywh, BoxXyxy, giou_xyxy, iou_xywh, iou_xyxy, nms};
