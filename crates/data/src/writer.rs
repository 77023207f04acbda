//! [`DatasetWriter`]: writes a dataset folder view by view, then the COCO file and manifest.
//!
//! ```text
//! DIR/rgb/<name>.png        8-bit RGB
//! DIR/depth/<name>.png      16-bit depth, millimetres, 0 = no return   (WriterOptions::depth_png)
//! DIR/pcd/<name>.pcd        organised cloud, camera frame, VIEWPOINT = pose  (WriterOptions::pcd)
//! DIR/cameras/<name>.json   intrinsics + pose
//! DIR/annotations.json      COCO, written by finish()
//! DIR/dataset.json          manifest, written by finish() LAST: marks the folder complete
//! ```
//! Every file goes through temp + rename. Until `finish()` returns there is no
//! `dataset.json`, and [`crate::Dataset::open`] refuses the folder.
//!
//! `add_view` takes `&self` and is safe to call from several threads (e.g. a rayon loop over
//! views): the files of a view are written by the calling thread, the COCO entries are
//! collected under a lock. The output does not depend on the call order: `finish()` sorts
//! the views by name and numbers images and annotations from 1 in that order.

use crate::camera_file::CameraFile;
use crate::coco::{CocoAnnotation, CocoCategory, CocoFile, CocoImage, SeqId, TOMATO_CATEGORY_ID};
use crate::error::{DataError, Result};
use crate::manifest::{
    FORMAT_NAME, FORMAT_VERSION, MANIFEST_FILE, Manifest, PcdStorage, PlantEntry,
};
use crate::pcd::{PcdEncoding, PcdLayout, write_pcd};
use crate::png_io::{write_depth_png, write_rgb_png};
use crate::view::{Split, ViewRecord};
use crate::world_frame::WorldFrame;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The COCO file's name inside a dataset folder.
pub const ANNOTATIONS_FILE: &str = "annotations.json";

/// What the writer stores besides the RGB image and the camera file.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Dataset name, recorded in the manifest.
    pub name: String,
    pub description: Option<String>,
    /// PCD files (the real data's format) and how; `None` = no PCD (saves ~8 MB a view at
    /// 960 x 540: the depth PNG + intrinsics hold the same geometry).
    pub pcd: Option<PcdStorage>,
    /// 16-bit depth PNGs (the compact form).
    pub depth_png: bool,
    /// The frame of the poses and the limits of the clouds, recorded in the manifest
    /// (`None`: not recorded; readers then supply the limits).
    pub world_frame: Option<WorldFrame>,
}

impl WriterOptions {
    /// Binary PCD in the standard layout, depth PNGs.
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            description: None,
            pcd: Some(PcdStorage {
                encoding: PcdEncoding::Binary,
                layout: PcdLayout::Standard,
            }),
            depth_png: true,
            world_frame: None,
        }
    }
}

struct Pending {
    name: String,
    image: CocoImage,
    annotations: Vec<CocoAnnotation>,
}

/// Writes a dataset folder. Create, `add_view` for each view, `finish`.
pub struct DatasetWriter {
    dir: PathBuf,
    options: WriterOptions,
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    names: HashSet<String>,
    /// plant -> (test plant?, views)
    plants: BTreeMap<String, (bool, usize)>,
    pending: Vec<Pending>,
}

/// True for names made of ASCII letters, digits, `_`, `-`, `.` (not starting with `.`).
pub fn is_valid_view_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
}

impl DatasetWriter {
    /// Creates the folder `dir`, which must be missing or empty: the writer never writes
    /// into an earlier dataset (that left a killed rewrite with neither the old nor the new
    /// one, and a smaller rewrite with the old views' files). To replace a dataset, write
    /// into a temporary sibling and swap it in ([`crate::replace::write_dir`]).
    pub fn create(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        if let Some(w) = &options.world_frame {
            w.limits
                .validate()
                .map_err(|e| DataError::invalid(&dir, "world_frame.limits", e.to_string()))?;
        }
        if dir.exists() {
            let mut entries = std::fs::read_dir(&dir).map_err(|e| DataError::io(&dir, e))?;
            if entries.next().is_some() {
                return Err(DataError::invalid(
                    &dir,
                    "folder",
                    "exists and is not empty (a dataset is replaced through a temporary \
                     sibling: motdetr_data::replace::write_dir)",
                ));
            }
        }
        for sub in ["rgb", "cameras"]
            .into_iter()
            .chain(options.depth_png.then_some("depth"))
            .chain(options.pcd.map(|_| "pcd"))
        {
            let p = dir.join(sub);
            std::fs::create_dir_all(&p).map_err(|e| DataError::io(&p, e))?;
        }
        Ok(Self {
            dir,
            options,
            state: Mutex::new(State::default()),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of views added so far.
    pub fn len(&self) -> usize {
        self.state.lock().map(|s| s.pending.len()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Checks a view and writes its files. Errors (naming the view and field) on a bad name,
    /// a duplicate name, sizes that disagree with the intrinsics, a view without depth or
    /// cloud, a plant seen in both the test and the train/val pool, or an invalid box.
    pub fn add_view(&self, view: &ViewRecord) -> Result<()> {
        let vpath = self.dir.join(format!("<view {}>", view.name));
        self.check(view, &vpath)?;
        {
            let mut s = self
                .state
                .lock()
                .map_err(|_| DataError::invalid(&vpath, "writer", "lock poisoned by a panic"))?;
            let is_test = view.split == Split::Test;
            if let Some((t, _)) = s.plants.get(&view.plant)
                && *t != is_test
            {
                return Err(DataError::invalid(
                    &vpath,
                    "split",
                    format!(
                        "plant `{}` already has {} views; a plant is either a test plant or in the train/val pool",
                        view.plant,
                        if *t { "test" } else { "train/val" }
                    ),
                ));
            }
            if !s.names.insert(view.name.clone()) {
                return Err(DataError::invalid(&vpath, "name", "duplicate view name"));
            }
            s.plants.entry(view.plant.clone()).or_insert((is_test, 0)).1 += 1;
        }
        let name = &view.name;
        let rel = |sub: &str, ext: &str| format!("{sub}/{name}.{ext}");
        let rgb_rel = rel("rgb", "png");
        let cam_rel = rel("cameras", "json");
        write_rgb_png(&self.dir.join(&rgb_rel), &view.rgb)?;
        CameraFile::new(view.intrinsics, view.pose).write(&self.dir.join(&cam_rel))?;
        let depth_rel = if self.options.depth_png {
            let r = rel("depth", "png");
            let depth = view
                .depth_map()
                .ok_or_else(|| DataError::invalid(&vpath, "depth", "no depth map or cloud"))?;
            write_depth_png(&self.dir.join(&r), &depth)?;
            Some(r)
        } else {
            None
        };
        let pcd_rel = if let Some(storage) = self.options.pcd {
            let r = rel("pcd", "pcd");
            let cloud = view.cloud_camera().ok_or_else(|| {
                DataError::invalid(&vpath, "cloud", "no cloud or depth map of the right size")
            })?;
            write_pcd(
                &self.dir.join(&r),
                &cloud,
                Some(&view.rgb),
                view.pose.to_viewpoint(),
                storage.encoding,
                storage.layout,
            )?;
            Some(r)
        } else {
            None
        };
        let image = CocoImage {
            id: 0,
            file_name: rgb_rel,
            width: view.intrinsics.width(),
            height: view.intrinsics.height(),
            seq: view.seq.clone(),
            frame: view.frame,
            plant: Some(view.plant.clone()),
            split: Some(view.split),
            capture: view.capture,
            depth_file: depth_rel,
            pcd_file: pcd_rel,
            camera_file: Some(cam_rel),
            extra: Default::default(),
        };
        let annotations = view
            .annotations
            .iter()
            .map(|a| CocoAnnotation {
                id: 0,
                image_id: 0,
                category_id: a.category_id,
                bbox: [a.bbox.x, a.bbox.y, a.bbox.w, a.bbox.h],
                area: a.area.unwrap_or(a.bbox.w * a.bbox.h),
                iscrowd: 0,
                seq: a
                    .seq
                    .clone()
                    .unwrap_or_else(|| SeqId::Str(view.plant.clone())),
                track_id: a.track_id,
                visible_fraction: a.visible_fraction,
                center_3d: a.center_3d,
                radius: a.radius,
                extra: Default::default(),
            })
            .collect();
        let mut s = self
            .state
            .lock()
            .map_err(|_| DataError::invalid(&vpath, "writer", "lock poisoned by a panic"))?;
        s.pending.push(Pending {
            name: view.name.clone(),
            image,
            annotations,
        });
        Ok(())
    }

    fn check(&self, v: &ViewRecord, p: &Path) -> Result<()> {
        if !is_valid_view_name(&v.name) {
            return Err(DataError::invalid(
                p,
                "name",
                "use ASCII letters, digits, `_`, `-`, `.` (not first)",
            ));
        }
        let (w, h) = (v.intrinsics.width(), v.intrinsics.height());
        if (v.rgb.width, v.rgb.height) != (w, h) || v.rgb.data.len() != w as usize * h as usize * 3
        {
            return Err(DataError::invalid(
                p,
                "rgb",
                format!(
                    "{}x{} ({} bytes) does not match the intrinsics' {w}x{h}",
                    v.rgb.width,
                    v.rgb.height,
                    v.rgb.data.len()
                ),
            ));
        }
        if let Some(d) = &v.depth
            && ((d.width, d.height) != (w, h) || d.metres.len() != w as usize * h as usize)
        {
            return Err(DataError::invalid(
                p,
                "depth",
                format!(
                    "{}x{} does not match the intrinsics' {w}x{h}",
                    d.width, d.height
                ),
            ));
        }
        if let Some(c) = &v.cloud
            && (c.width(), c.height()) != (w as usize, h as usize)
        {
            return Err(DataError::invalid(
                p,
                "cloud",
                format!(
                    "{}x{} does not match the intrinsics' {w}x{h}",
                    c.width(),
                    c.height()
                ),
            ));
        }
        if v.depth.is_none() && v.cloud.is_none() {
            return Err(DataError::invalid(
                p,
                "depth",
                "a view needs a depth map or an organised cloud",
            ));
        }
        let mut ids = HashSet::new();
        for (k, a) in v.annotations.iter().enumerate() {
            // The file lists one category, the tomato: any other id would name none.
            if a.category_id != TOMATO_CATEGORY_ID {
                return Err(DataError::invalid(
                    p,
                    format!("annotations[{k}].category_id"),
                    format!(
                        "{}: a dataset holds one class, the tomato (category {TOMATO_CATEGORY_ID})",
                        a.category_id
                    ),
                ));
            }
            if !a.bbox.is_valid() {
                return Err(DataError::invalid(
                    p,
                    format!("annotations[{k}].bbox"),
                    format!("not a box: {:?}", a.bbox),
                ));
            }
            if !ids.insert((a.seq.clone(), a.track_id)) {
                return Err(DataError::invalid(
                    p,
                    format!("annotations[{k}].track_id"),
                    format!("track {} twice in one view", a.track_id),
                ));
            }
            if let Some(f) = a.visible_fraction
                && !(0.0..=1.0).contains(&f)
            {
                return Err(DataError::invalid(
                    p,
                    format!("annotations[{k}].visible_fraction"),
                    format!("{f} is not in [0, 1]"),
                ));
            }
        }
        Ok(())
    }

    /// Writes `annotations.json`, then `dataset.json`, and returns the manifest.
    pub fn finish(self) -> Result<Manifest> {
        let state = self
            .state
            .into_inner()
            .map_err(|_| DataError::invalid(&self.dir, "writer", "lock poisoned by a panic"))?;
        let mut pending = state.pending;
        pending.sort_by(|a, b| a.name.cmp(&b.name));
        let mut coco = CocoFile {
            info: Some(
                serde_json::json!({"description": self.options.name, "format": FORMAT_NAME, "version": FORMAT_VERSION}),
            ),
            images: Vec::with_capacity(pending.len()),
            annotations: Vec::new(),
            categories: vec![CocoCategory::tomato()],
        };
        let mut splits: BTreeMap<Split, usize> = BTreeMap::new();
        for (i, p) in pending.into_iter().enumerate() {
            let image_id = i as u64 + 1;
            let mut image = p.image;
            image.id = image_id;
            *splits
                .entry(image.split.unwrap_or(Split::Train))
                .or_default() += 1;
            coco.images.push(image);
            for mut a in p.annotations {
                a.id = coco.annotations.len() as u64 + 1;
                a.image_id = image_id;
                coco.annotations.push(a);
            }
        }
        let ann_path = self.dir.join(ANNOTATIONS_FILE);
        coco.write(&ann_path)?;
        let manifest = Manifest {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            name: self.options.name.clone(),
            annotations_file: ANNOTATIONS_FILE.into(),
            num_views: coco.images.len(),
            num_annotations: coco.annotations.len(),
            pcd: self.options.pcd,
            depth_png: self.options.depth_png,
            splits,
            plants: state
                .plants
                .into_iter()
                .map(|(name, (test, n))| PlantEntry {
                    name,
                    split: if test { Split::Test } else { Split::Train },
                    num_views: n,
                })
                .collect(),
            description: self.options.description.clone(),
            world_frame: self.options.world_frame,
        };
        manifest.write(&self.dir.join(MANIFEST_FILE))?;
        Ok(manifest)
    }
}
