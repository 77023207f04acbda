//! A tracking run as a Rerun recording (`.rrd`, feature `rerun`): every frame on a `frame`
//! sequence timeline, to watch in the Rerun viewer (`pip install rerun-sdk==0.36.*`, then
//! `rerun FILE.rrd`) which object got which identity, where an identity switched and how the
//! 3D map grows.
//!
//! [`TrackingRecording`] takes plain per-frame data ([`FrameData`]), like the rest of the
//! crate, so any program that tracks can record without this crate knowing its types.
//!
//! # Entity paths
//! | path | archetype | what |
//! |---|---|---|
//! | `world` | ViewCoordinates (static) | the world frame, right-handed, z up (both world frames of the datasets) |
//! | `world/camera` | Transform3D | the camera pose, world <- camera |
//! | `world/camera/image` | Pinhole, Image | the intrinsics (OpenCV camera frame: x right, y down, z forward) and the RGB view |
//! | `world/camera/image/boxes` | Boxes2D | the tracker's boxes, coloured by track id, labelled `id score` (untracked detections white, labelled by score) |
//! | `world/camera/image/truth` | Boxes2D | the ground-truth boxes, grey, labelled `gt id` |
//! | `world/camera/image/switches` | Boxes2D | the ground-truth boxes of this frame's identity switches, red, labelled `gt 7: 3 -> 9` |
//! | `world/points` | Points3D | the view's coloured point cloud in the world frame |
//! | `world/tracks` | Points3D | this frame's 3D positions, coloured and labelled by track id |
//! | `world/map` | Ellipsoids3D | the tracker's map: each object's position with its 1-sigma covariance ellipsoid (half-sizes the square roots of the eigenvalues, rotated to the eigenvectors), coloured and labelled by track id |
//! | `world/truth` | Points3D | the true object centres, grey, labelled `gt id` |
//! | `world/switches` | Points3D | the true centres of this frame's switched objects, red |
//! | `id_switches` | TextLog | one line per identity switch: `frame 12: gt 7 switched from track 3 to 9` |
//! | `metrics/id_switches` | Scalars | identity switches so far |
//!
//! Every per-frame entity is logged at every frame, empty when the frame has nothing for it,
//! so the viewer never shows a stale box from an earlier frame. The colour of a track id is
//! [`crate::id_colour`], the overlays' colour.
//!
//! The file is written to `<path>.tmp` beside `path` and renamed over `path` by
//! [`TrackingRecording::finish`] (as every file of the project is written): a killed run
//! leaves at most the `.tmp` file, and one dropped without `finish` removes it.
//! [`read_summary`] reads a file back with Rerun's own decoder.

use crate::error::VizError;
use crate::overlay::id_colour;
use motdetr_data::RgbImage;
use motdetr_geometry::{BoxXywh, CameraPose, Intrinsics};
use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The sequence timeline every frame is logged on (1-based frame numbers).
pub const FRAME_TIMELINE: &str = "frame";

/// The entity paths of [`TrackingRecording`] (see the module docs).
pub mod paths {
    pub const WORLD: &str = "world";
    pub const CAMERA: &str = "world/camera";
    pub const IMAGE: &str = "world/camera/image";
    pub const BOXES: &str = "world/camera/image/boxes";
    pub const TRUTH_BOXES: &str = "world/camera/image/truth";
    pub const SWITCH_BOXES: &str = "world/camera/image/switches";
    pub const POINTS: &str = "world/points";
    pub const TRACKS: &str = "world/tracks";
    pub const MAP: &str = "world/map";
    pub const TRUTH: &str = "world/truth";
    pub const SWITCHES: &str = "world/switches";
    pub const SWITCH_LOG: &str = "id_switches";
    pub const SWITCH_COUNT: &str = "metrics/id_switches";
    /// The entities logged at every frame (empty when the frame has nothing for them).
    pub const PER_FRAME: [&str; 10] = [
        CAMERA,
        BOXES,
        TRUTH_BOXES,
        SWITCH_BOXES,
        POINTS,
        TRACKS,
        MAP,
        TRUTH,
        SWITCHES,
        SWITCH_COUNT,
    ];
}

/// Radius of a track's or a true centre's point, metres (a small tomato's).
const POSITION_RADIUS: f32 = 0.01;
/// Radius of a cloud point, metres.
const CLOUD_RADIUS: f32 = 0.002;
const TRUTH_COLOUR: [u8; 3] = [200, 200, 200];
const SWITCH_COLOUR: [u8; 3] = [255, 30, 30];

/// A 2D box: the tracker's (with its track id, or `None` for an untracked detection) or a
/// ground-truth one (with the object's id).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameBox {
    /// Pixels, top-left corner and size (box coordinates, pixel-edge convention).
    pub bbox: BoxXywh,
    pub id: Option<i64>,
    /// Detector confidence, shown in the label; `None` shows none.
    pub score: Option<f64>,
}

/// A 3D position (world frame, metres) with its track or object id.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePosition {
    pub id: i64,
    pub position: [f64; 3],
}

/// One object of the tracker's map: position and covariance (world frame, metres, m^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapEntry {
    pub id: i64,
    pub position: [f64; 3],
    /// Row-major 3 x 3, symmetric positive semi-definite.
    pub covariance: [[f64; 3]; 3],
}

/// A world-frame point of the view's cloud and its RGB colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudPoint {
    pub position: [f32; 3],
    pub colour: [u8; 3],
}

/// One identity switch (as the metrics crate's CLEAR MOT counts them): ground-truth object
/// `gt_id`, last matched to track `from`, is matched to track `to` in this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SwitchMark {
    pub gt_id: i64,
    pub from: i64,
    pub to: i64,
}

/// The camera of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameCamera {
    /// World <- camera.
    pub pose: CameraPose,
    pub intrinsics: Intrinsics,
}

/// Everything one frame shows; every part is optional (empty or `None`).
#[derive(Debug, Clone, Default)]
pub struct FrameData<'a> {
    /// 1-based; frames are logged in increasing order.
    pub frame: u32,
    pub camera: Option<FrameCamera>,
    /// The RGB view; its size must match the camera's intrinsics when both are given.
    pub image: Option<&'a RgbImage>,
    pub cloud: &'a [CloudPoint],
    /// The tracker's boxes of this frame.
    pub boxes: Vec<FrameBox>,
    /// The tracker's 3D positions of this frame.
    pub positions: Vec<FramePosition>,
    /// The tracker's map after this frame.
    pub map: Vec<MapEntry>,
    pub truth_boxes: Vec<FrameBox>,
    pub truth_positions: Vec<FramePosition>,
    /// This frame's identity switches.
    pub switches: Vec<SwitchMark>,
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingWritten {
    pub path: PathBuf,
    pub frames: usize,
    pub id_switches: usize,
}

/// A recording being written (see the module docs); [`TrackingRecording::finish`] puts it
/// under its name.
pub struct TrackingRecording {
    rec: Option<rerun::RecordingStream>,
    path: PathBuf,
    tmp: PathBuf,
    frames: usize,
    last_frame: u32,
    switches: usize,
}

impl TrackingRecording {
    /// Starts a recording to `path` (written to `<path>.tmp` until [`Self::finish`]).
    /// `name` names the recording in the viewer (e.g. the sequence). The folder must exist.
    pub fn create(path: &Path, name: &str) -> Result<Self, VizError> {
        check_path(path)?;
        let tmp = motdetr_data::atomic::temp_path(path);
        let rec = rerun::RecordingStreamBuilder::new("motdetr")
            .recording_name(name)
            .save(&tmp)
            .map_err(|e| VizError::Rerun {
                path: tmp.clone(),
                message: e.to_string(),
            })?;
        let mut this = Self {
            rec: Some(rec),
            path: path.to_path_buf(),
            tmp,
            frames: 0,
            last_frame: 0,
            switches: 0,
        };
        this.log_static()?;
        Ok(this)
    }

    fn rec(&self) -> &rerun::RecordingStream {
        // Only `finish` (which consumes self) and `drop` take it.
        self.rec.as_ref().expect("the stream lives until finish")
    }

    fn sdk<T>(&self, r: Result<T, impl std::fmt::Display>) -> Result<T, VizError> {
        r.map_err(|e| VizError::Rerun {
            path: self.tmp.clone(),
            message: e.to_string(),
        })
    }

    fn log_static(&mut self) -> Result<(), VizError> {
        let r = self
            .rec()
            .log_static(paths::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        self.sdk(r)
    }

    /// Frames logged so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Logs one frame. Bad data (a frame number not after the last one, a non-finite
    /// position, covariance or box, an image that does not fit the intrinsics) is refused
    /// with an error naming the frame and the value, and nothing of the frame is logged.
    pub fn log_frame(&mut self, f: &FrameData) -> Result<(), VizError> {
        self.check(f)?;
        let rec = self.rec();
        rec.set_time_sequence(FRAME_TIMELINE, i64::from(f.frame));
        if let Some(cam) = &f.camera {
            let iso = cam.pose.camera_to_world;
            let t = iso.translation.vector;
            let q = iso.rotation;
            let transform = rerun::Transform3D::from_translation_rotation(
                [t.x as f32, t.y as f32, t.z as f32],
                rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
            );
            self.sdk(rec.log(paths::CAMERA, &transform))?;
            let k = &cam.intrinsics;
            // Rerun's image coordinates put a pixel's centre at +0.5 (the boxes' pixel-edge
            // convention); OpenCV's principal point is in centre-at-0 coordinates.
            let (px, py) = Intrinsics::to_box_coords(k.cx(), k.cy());
            let pinhole = rerun::Pinhole::from_focal_length_and_resolution(
                [k.fx() as f32, k.fy() as f32],
                [k.width() as f32, k.height() as f32],
            )
            .with_principal_point([px as f32, py as f32])
            .with_camera_xyz(rerun::components::ViewCoordinates::RDF)
            .with_image_plane_distance(0.1);
            self.sdk(rec.log(paths::IMAGE, &pinhole))?;
        }
        if let Some(img) = f.image {
            let image = rerun::Image::from_rgb24(img.data.clone(), [img.width, img.height]);
            self.sdk(rec.log(paths::IMAGE, &image))?;
        }
        self.sdk(rec.log(paths::BOXES, &boxes(&f.boxes, false)))?;
        self.sdk(rec.log(paths::TRUTH_BOXES, &boxes(&f.truth_boxes, true)))?;

        let cloud = rerun::Points3D::new(f.cloud.iter().map(|p| p.position))
            .with_colors(f.cloud.iter().map(|p| rgb(p.colour)))
            .with_radii([CLOUD_RADIUS]);
        self.sdk(rec.log(paths::POINTS, &cloud))?;
        self.sdk(rec.log(paths::TRACKS, &positions(&f.positions, None)))?;
        self.sdk(rec.log(
            paths::TRUTH,
            &positions(&f.truth_positions, Some(TRUTH_COLOUR)),
        ))?;
        self.sdk(rec.log(paths::MAP, &map(&f.map)))?;

        // The switches: the switched objects' true boxes and centres where the frame has
        // them, and a line each in the log.
        let marked: Vec<(BoxXywh, &SwitchMark)> = f
            .switches
            .iter()
            .filter_map(|s| {
                let b = f.truth_boxes.iter().find(|b| b.id == Some(s.gt_id))?;
                Some((b.bbox, s))
            })
            .collect();
        let switch_boxes = rerun::Boxes2D::from_mins_and_sizes(
            marked.iter().map(|(b, _)| [b.x as f32, b.y as f32]),
            marked.iter().map(|(b, _)| [b.w as f32, b.h as f32]),
        )
        .with_colors([rgb(SWITCH_COLOUR)])
        .with_labels(
            marked
                .iter()
                .map(|(_, s)| format!("gt {}: {} -> {}", s.gt_id, s.from, s.to)),
        );
        self.sdk(rec.log(paths::SWITCH_BOXES, &switch_boxes))?;
        let centres: Vec<[f32; 3]> = f
            .switches
            .iter()
            .filter_map(|s| f.truth_positions.iter().find(|p| p.id == s.gt_id))
            .map(|p| p.position.map(|v| v as f32))
            .collect();
        let switch_points = rerun::Points3D::new(centres)
            .with_colors([rgb(SWITCH_COLOUR)])
            .with_radii([2.0 * POSITION_RADIUS]);
        self.sdk(rec.log(paths::SWITCHES, &switch_points))?;
        for s in &f.switches {
            let line = format!(
                "frame {}: gt {} switched from track {} to {}",
                f.frame, s.gt_id, s.from, s.to
            );
            let log = rerun::TextLog::new(line).with_level(rerun::TextLogLevel::WARN);
            self.sdk(rec.log(paths::SWITCH_LOG, &log))?;
        }
        let total = self.switches + f.switches.len();
        self.sdk(rec.log(paths::SWITCH_COUNT, &rerun::Scalars::single(total as f64)))?;

        self.switches = total;
        self.frames += 1;
        self.last_frame = f.frame;
        Ok(())
    }

    fn check(&self, f: &FrameData) -> Result<(), VizError> {
        let at = format!("frame {}", f.frame);
        let bad = |message: String| VizError::Input {
            what: "recording",
            path: self.path.clone(),
            message: format!("{at}: {message}"),
        };
        if f.frame == 0 || f.frame <= self.last_frame {
            return Err(bad(format!(
                "frames count from 1 and increase (the last one logged was {})",
                self.last_frame
            )));
        }
        if let (Some(cam), Some(img)) = (&f.camera, f.image)
            && (cam.intrinsics.width(), cam.intrinsics.height()) != (img.width, img.height)
        {
            return Err(bad(format!(
                "the image is {} x {} but the intrinsics are {} x {}",
                img.width,
                img.height,
                cam.intrinsics.width(),
                cam.intrinsics.height()
            )));
        }
        if let Some(img) = f.image
            && img.data.len() != img.width as usize * img.height as usize * 3
        {
            return Err(bad(format!(
                "the image holds {} bytes, not {} x {} x 3",
                img.data.len(),
                img.width,
                img.height
            )));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (what, list) in [("box", &f.boxes), ("ground-truth box", &f.truth_boxes)] {
            if let Some(b) = list.iter().find(|b| {
                let bb = b.bbox;
                !finite(&[bb.x, bb.y, bb.w, bb.h]) || !b.score.is_none_or(f64::is_finite)
            }) {
                return Err(bad(format!(
                    "{what} of id {:?} is not finite: {:?}, score {:?}",
                    b.id, b.bbox, b.score
                )));
            }
        }
        for (what, list) in [
            ("track", &f.positions),
            ("ground-truth object", &f.truth_positions),
        ] {
            if let Some(p) = list.iter().find(|p| !finite(&p.position)) {
                return Err(bad(format!(
                    "{what} {}'s position {:?} is not finite",
                    p.id, p.position
                )));
            }
        }
        if let Some(p) = f
            .cloud
            .iter()
            .find(|p| !p.position.iter().all(|x| x.is_finite()))
        {
            return Err(bad(format!(
                "a cloud point {:?} is not finite (leave invalid points out)",
                p.position
            )));
        }
        for m in &f.map {
            if !finite(&m.position) || !m.covariance.iter().all(|r| finite(r)) {
                return Err(bad(format!(
                    "map object {}: position {:?} or covariance {:?} is not finite",
                    m.id, m.position, m.covariance
                )));
            }
        }
        Ok(())
    }

    /// Writes the rest of the file and renames it over the path. A recording without a
    /// frame is refused (its `.tmp` file removed).
    pub fn finish(mut self) -> Result<RecordingWritten, VizError> {
        if self.frames == 0 {
            return Err(VizError::Input {
                what: "recording",
                path: self.path.clone(),
                message: "no frame was logged".into(),
            });
        }
        let rec = self.rec.take().expect("the stream lives until finish");
        let flushed = rec.flush_blocking();
        // Dropping the last handle ends the file writer, which writes the footer.
        drop(rec);
        if let Err(e) = flushed {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(VizError::Rerun {
                path: self.tmp.clone(),
                message: e.to_string(),
            });
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| VizError::Rerun {
            path: self.path.clone(),
            message: format!("renaming {} over it: {e}", self.tmp.display()),
        })?;
        Ok(RecordingWritten {
            path: self.path.clone(),
            frames: self.frames,
            id_switches: self.switches,
        })
    }
}

impl Drop for TrackingRecording {
    fn drop(&mut self) {
        // Not finished (an error on the way): no half recording under any name.
        if let Some(rec) = self.rec.take() {
            drop(rec);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Refuses a path [`TrackingRecording::create`] would refuse (a folder, a missing folder),
/// so that a program can check it before a long run.
pub fn check_path(path: &Path) -> Result<(), VizError> {
    let bad = |message: String| VizError::Input {
        what: "recording",
        path: path.to_path_buf(),
        message,
    };
    if path.file_name().is_none() || path.is_dir() {
        return Err(bad("is a folder; give a file name such as run.rrd".into()));
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(parent) = parent
        && !parent.is_dir()
    {
        return Err(bad(format!(
            "its folder {} does not exist",
            parent.display()
        )));
    }
    Ok(())
}

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

fn boxes(list: &[FrameBox], truth: bool) -> rerun::Boxes2D {
    let label = |b: &FrameBox| match (truth, b.id, b.score) {
        (true, Some(id), _) => format!("gt {id}"),
        (_, Some(id), Some(s)) => format!("{id} {s:.2}"),
        (_, Some(id), None) => format!("{id}"),
        (_, None, Some(s)) => format!("{s:.2}"),
        (_, None, None) => String::new(),
    };
    rerun::Boxes2D::from_mins_and_sizes(
        list.iter().map(|b| [b.bbox.x as f32, b.bbox.y as f32]),
        list.iter().map(|b| [b.bbox.w as f32, b.bbox.h as f32]),
    )
    .with_colors(
        list.iter()
            .map(|b| rgb(if truth { TRUTH_COLOUR } else { id_colour(b.id) })),
    )
    .with_labels(list.iter().map(label))
}

fn positions(list: &[FramePosition], colour: Option<[u8; 3]>) -> rerun::Points3D {
    rerun::Points3D::new(list.iter().map(|p| p.position.map(|v| v as f32)))
        .with_colors(
            list.iter()
                .map(|p| rgb(colour.unwrap_or_else(|| id_colour(Some(p.id))))),
        )
        .with_radii([POSITION_RADIUS])
        .with_labels(list.iter().map(|p| match colour {
            Some(_) => format!("gt {}", p.id),
            None => format!("{}", p.id),
        }))
}

/// Half-sizes (1 sigma) and rotation of a covariance's ellipsoid: the square roots of the
/// eigenvalues along the eigenvectors. Negative eigenvalues (rounding) count as 0.
pub fn ellipsoid(covariance: &[[f64; 3]; 3]) -> ([f64; 3], UnitQuaternion<f64>) {
    let c = covariance;
    let m = Matrix3::from_fn(|i, j| 0.5 * (c[i][j] + c[j][i]));
    let eig = SymmetricEigen::new(m);
    let mut vectors = eig.eigenvectors;
    // A proper rotation: flip one axis of a reflection.
    if vectors.determinant() < 0.0 {
        vectors.column_mut(2).neg_mut();
    }
    let rotation = UnitQuaternion::from_matrix(&vectors);
    let half = [0, 1, 2].map(|k| eig.eigenvalues[k].max(0.0).sqrt());
    (half, rotation)
}

fn map(list: &[MapEntry]) -> rerun::Ellipsoids3D {
    let shapes: Vec<([f64; 3], UnitQuaternion<f64>)> =
        list.iter().map(|m| ellipsoid(&m.covariance)).collect();
    rerun::Ellipsoids3D::from_centers_and_half_sizes(
        list.iter().map(|m| m.position.map(|v| v as f32)),
        shapes.iter().map(|(h, _)| h.map(|v| v as f32)),
    )
    .with_quaternions(shapes.iter().map(|(_, q)| {
        rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32])
    }))
    .with_colors(list.iter().map(|m| rgb(id_colour(Some(m.id)))))
    .with_labels(list.iter().map(|m| format!("{}", m.id)))
}

/// What an `.rrd` file holds, read with Rerun's own decoder.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RrdSummary {
    /// Every entity path with data (without the leading `/`), with the number of rows
    /// logged on the `frame` timeline (0 for static data).
    pub entities: BTreeMap<String, usize>,
    /// The distinct `frame` timeline values of all rows.
    pub frames: BTreeSet<i64>,
}

/// Reads `path` with Rerun's decoder: its entities and frames (see [`RrdSummary`]).
pub fn read_summary(path: &Path) -> Result<RrdSummary, VizError> {
    let fail = |message: String| VizError::Rerun {
        path: path.to_path_buf(),
        message,
    };
    let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    let messages = DecoderApp::decode_eager(std::io::BufReader::new(file))
        .map_err(|e| fail(format!("not a Rerun recording: {e}")))?;
    let mut summary = RrdSummary::default();
    let mut decoded = 0;
    for msg in messages {
        let msg = msg.map_err(|e| fail(format!("decoding: {e}")))?;
        decoded += 1;
        let LogMsg::ArrowMsg(_, arrow) = msg else {
            continue;
        };
        let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| fail(format!("a chunk: {e}")))?;
        let entity = chunk.entity_path().to_string();
        let rows = summary
            .entities
            .entry(entity.trim_start_matches('/').to_string())
            .or_insert(0);
        if let Some((_, times)) = chunk
            .timelines()
            .iter()
            .find(|(name, _)| name.as_str() == FRAME_TIMELINE)
        {
            *rows += times.times_raw().len();
            summary.frames.extend(times.times_raw().iter().copied());
        }
    }
    // The decoder reads a file too short for its header as an empty stream.
    if decoded == 0 {
        return Err(fail("not a Rerun recording: no message in it".into()));
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ellipsoid_of_a_covariance_has_its_axes_and_sigmas() {
        // Variances 4 and 1 in the xy plane, rotated by 30 degrees; 9 along z.
        let a = 30f64.to_radians();
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), a);
        let c = r.matrix()
            * Matrix3::from_diagonal(&nalgebra::Vector3::new(4.0, 1.0, 9.0))
            * r.matrix().transpose();
        let cov = [0, 1, 2].map(|i| [0, 1, 2].map(|j| c[(i, j)]));
        let (half, q) = ellipsoid(&cov);
        // Each half-size along its rotated axis reproduces the covariance: R diag(h^2) R^T.
        let back = q.to_rotation_matrix().matrix()
            * Matrix3::from_diagonal(&nalgebra::Vector3::from(half.map(|h| h * h)))
            * q.to_rotation_matrix().matrix().transpose();
        assert!((back - c).abs().max() < 1e-12, "{back} vs {c}");
        let mut sorted = half;
        sorted.sort_by(f64::total_cmp);
        for (h, want) in sorted.iter().zip([1.0, 2.0, 3.0]) {
            assert!((h - want).abs() < 1e-12, "{half:?}");
        }
        // Rounding below zero gives a flat axis, not NaN.
        let (flat, _) = ellipsoid(&[[1.0, 0.0, 0.0], [0.0, -1e-18, 0.0], [0.0, 0.0, 1.0]]);
        assert!(flat.iter().all(|h| h.is_finite()) && flat.contains(&0.0));
    }
}
