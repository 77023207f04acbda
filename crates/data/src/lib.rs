//! The MOT-DETR dataset on disk, in the authors' real-data format, and the tracking
//! sequences built from it.
//!
//! * [`view`]: one viewpoint in memory ([`ViewRecord`]): RGB, depth, organised cloud,
//!   intrinsics, pose, annotated tomatoes.
//! * [`writer`] / [`dataset`]: [`DatasetWriter`] writes a folder (atomic files, manifest
//!   last), [`Dataset`] reads it back.
//! * [`coco`]: COCO JSON with the authors' `seq` / `track_id` fields.
//! * [`pcd`]: organised PCD files (PCL / Open3D compatible), both row/column conventions.
//! * [`png_io`]: RGB PNG and 16-bit millimetre depth PNG.
//! * [`camera_file`], [`manifest`]: the small JSON files; [`world_frame`]: the frame of a
//!   dataset's poses and the workspace limits of its clouds.
//! * [`split`]: train / val / test by plant (Table 1 of the paper).
//! * [`import`]: the authors' real-data folder (COCO + PCD with VIEWPOINT) into a dataset.
//! * [`replace`]: a folder built in a temporary sibling and swapped in whole.
//! * [`tour`], [`sequences`], [`mot_gt`]: Real-Sort, Real-Random and Synthetic-Random
//!   sequences, written as MOTChallenge ground truth in TrackEval's layout.
//!
//! The on-disk format is specified field by field in `crates/data/README.md`.

pub mod atomic;
pub mod camera_file;
pub mod coco;
pub mod dataset;
pub mod error;
pub mod import;
pub mod manifest;
pub mod mot_gt;
pub mod pcd;
pub mod png_io;
pub mod replace;
pub mod sequences;
pub mod split;
pub mod tour;
pub mod view;
pub mod world_frame;
pub mod writer;

pub use camera_file::CameraFile;
pub use coco::{CocoAnnotation, CocoCategory, CocoFile, CocoImage, SeqId, TOMATO_CATEGORY_ID};
pub use dataset::Dataset;
pub use error::{DataError, Result};
pub use import::{ImportOptions, ImportSummary, import_authors_layout};
pub use manifest::{MANIFEST_FILE, Manifest, PcdStorage, PlantEntry};
pub use pcd::{LayoutHint, PcdCloud, PcdEncoding, PcdLayout, read_pcd, write_pcd};
pub use png_io::{DEPTH_SCALE_M, read_depth_png, read_rgb_png, write_depth_png, write_rgb_png};
pub use sequences::{
    Experiment, Repetition, SequenceManifest, SequenceOptions, SequenceSpec, build_sequences,
    write_sequences,
};
pub use split::SplitPlan;
pub use view::{CaptureKind, DepthMap, RgbImage, Split, ViewAnnotation, ViewRecord};
pub use world_frame::{FrameKind, WorldFrame};
pub use writer::{ANNOTATIONS_FILE, DatasetWriter, WriterOptions};
