//! [`Dataset`]: a complete dataset folder, opened for reading.
//!
//! `open` reads the manifest (refusing a folder without one: see `writer.rs`) and the COCO
//! file; the per-view files are read on demand by [`Dataset::view`] (everything) or
//! [`Dataset::camera`] (only the small camera JSON, e.g. to sort views by pose).

use crate::camera_file::CameraFile;
use crate::coco::{CocoAnnotation, CocoFile, CocoImage};
use crate::error::{DataError, Result};
use crate::manifest::{MANIFEST_FILE, Manifest};
use crate::pcd::{LayoutHint, read_pcd};
use crate::png_io::{read_depth_png, read_rgb_png};
use crate::view::{Split, ViewAnnotation, ViewRecord};
use crate::world_frame::WorldFrame;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A complete dataset folder.
#[derive(Debug, Clone)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    coco: CocoFile,
    annotations_by_image: Vec<Vec<usize>>,
    index_by_name: HashMap<String, usize>,
    pcd_hint: Option<LayoutHint>,
}

/// The view name of an image: the file stem of `file_name`.
pub fn view_name(image: &CocoImage) -> String {
    Path::new(&image.file_name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| image.file_name.clone())
}

impl Dataset {
    /// Opens `dir`: needs `dir/dataset.json` (else [`DataError::Incomplete`]) and the COCO
    /// file it names. PCD files are read in the layout the manifest records.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        if !dir.is_dir() {
            return Err(DataError::io(
                &dir,
                std::io::Error::new(std::io::ErrorKind::NotFound, "dataset folder not found"),
            ));
        }
        let mpath = dir.join(MANIFEST_FILE);
        if !mpath.exists() {
            return Err(DataError::Incomplete { dir });
        }
        let manifest = Manifest::read(&mpath)?;
        let cpath = dir.join(&manifest.annotations_file);
        let coco = CocoFile::read(&cpath)?;
        if coco.images.len() != manifest.num_views
            || coco.annotations.len() != manifest.num_annotations
        {
            return Err(DataError::invalid(
                &cpath,
                "images",
                format!(
                    "{} images / {} annotations, the manifest says {} / {}",
                    coco.images.len(),
                    coco.annotations.len(),
                    manifest.num_views,
                    manifest.num_annotations
                ),
            ));
        }
        let mut index_by_name = HashMap::new();
        for (i, im) in coco.images.iter().enumerate() {
            if index_by_name.insert(view_name(im), i).is_some() {
                return Err(DataError::invalid(
                    &cpath,
                    format!("images[{i}].file_name"),
                    format!("duplicate view name `{}`", view_name(im)),
                ));
            }
        }
        let annotations_by_image = coco.annotations_by_image();
        let pcd_hint = manifest.pcd.map(|s| LayoutHint::Explicit(s.layout));
        Ok(Self {
            dir,
            manifest,
            coco,
            annotations_by_image,
            index_by_name,
            pcd_hint,
        })
    }

    /// Reads PCD files with this layout hint instead of the manifest's (e.g. `Auto` for a
    /// converted real data set whose convention is unknown).
    pub fn with_pcd_layout(mut self, hint: LayoutHint) -> Self {
        self.pcd_hint = Some(hint);
        self
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }
    /// The frame of the poses and the limits of the clouds, as `dataset.json` records them
    /// (`None` for a dataset written before the field existed).
    pub fn world_frame(&self) -> Option<&WorldFrame> {
        self.manifest.world_frame.as_ref()
    }
    pub fn coco(&self) -> &CocoFile {
        &self.coco
    }
    /// Number of views.
    pub fn len(&self) -> usize {
        self.coco.images.len()
    }
    pub fn is_empty(&self) -> bool {
        self.coco.images.is_empty()
    }
    /// The COCO entry of view `i` (views are in `annotations.json` order).
    pub fn image(&self, i: usize) -> &CocoImage {
        &self.coco.images[i]
    }
    /// The view name (file stem) of view `i`.
    pub fn name(&self, i: usize) -> String {
        view_name(&self.coco.images[i])
    }
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.index_by_name.get(name).copied()
    }
    /// The COCO annotations of view `i`, in file order.
    pub fn annotations(&self, i: usize) -> impl Iterator<Item = &CocoAnnotation> {
        self.annotations_by_image[i]
            .iter()
            .map(|&k| &self.coco.annotations[k])
    }
    /// The split of view `i` (`train` when the image has no `split`).
    pub fn split(&self, i: usize) -> Split {
        self.coco.images[i].split.unwrap_or(Split::Train)
    }
    /// Indices of the views whose COCO entry satisfies `pred`.
    pub fn indices_where(&self, pred: impl Fn(&CocoImage) -> bool) -> Vec<usize> {
        (0..self.len())
            .filter(|&i| pred(&self.coco.images[i]))
            .collect()
    }

    fn check_index(&self, i: usize) -> Result<()> {
        if i >= self.len() {
            return Err(DataError::invalid(
                &self.dir,
                "view",
                format!("index {i} out of range (dataset has {} views)", self.len()),
            ));
        }
        Ok(())
    }

    fn camera_path(&self, i: usize) -> Result<PathBuf> {
        let im = &self.coco.images[i];
        let rel = im.camera_file.as_ref().ok_or_else(|| {
            DataError::invalid(
                &self.dir.join(&self.manifest.annotations_file),
                format!("images[{i}].camera_file"),
                "missing",
            )
        })?;
        Ok(self.dir.join(rel))
    }

    /// The intrinsics and pose of view `i` (reads only the camera JSON).
    pub fn camera(&self, i: usize) -> Result<CameraFile> {
        self.check_index(i)?;
        let path = self.camera_path(i)?;
        let cam = CameraFile::read(&path)?;
        let im = &self.coco.images[i];
        if (cam.intrinsics.width(), cam.intrinsics.height()) != (im.width, im.height) {
            return Err(DataError::invalid(
                &path,
                "intrinsics",
                format!(
                    "{}x{} does not match the image entry's {}x{}",
                    cam.intrinsics.width(),
                    cam.intrinsics.height(),
                    im.width,
                    im.height
                ),
            ));
        }
        Ok(cam)
    }

    /// Reads view `i` completely: RGB (from the PNG, or from the PCD's colours when the
    /// PNG is absent), depth (PNG) and cloud (PCD) when the dataset has them, camera, and
    /// annotations. The record equals what was given to `add_view`, up to the depth PNG's
    /// millimetre quantisation, with `cloud` filled from the PCD when one was written, and
    /// with `seq` of each annotation set to the value on disk.
    pub fn view(&self, i: usize) -> Result<ViewRecord> {
        self.check_index(i)?;
        let im = &self.coco.images[i];
        let cam = self.camera(i)?;
        let (w, h) = (im.width, im.height);
        let cloud_file = match &im.pcd_file {
            Some(rel) => {
                let path = self.dir.join(rel);
                let hint = self.pcd_hint.unwrap_or(LayoutHint::Auto {
                    image_width: w,
                    image_height: h,
                });
                let pcd = read_pcd(&path, hint)?;
                if (pcd.cloud.width(), pcd.cloud.height()) != (w as usize, h as usize) {
                    return Err(DataError::pcd(
                        &path,
                        "WIDTH",
                        format!(
                            "cloud is {}x{} in image orientation, the image is {w}x{h} (wrong layout?)",
                            pcd.cloud.width(),
                            pcd.cloud.height()
                        ),
                    ));
                }
                Some((path, pcd))
            }
            None => None,
        };
        let rgb_path = self.dir.join(&im.file_name);
        let rgb =
            if rgb_path.exists() || cloud_file.as_ref().and_then(|c| c.1.rgb.as_ref()).is_none() {
                let rgb = read_rgb_png(&rgb_path)?;
                if (rgb.width, rgb.height) != (w, h) {
                    return Err(DataError::png(
                        &rgb_path,
                        format!(
                            "image is {}x{}, the COCO entry says {w}x{h}",
                            rgb.width, rgb.height
                        ),
                    ));
                }
                rgb
            } else {
                cloud_file
                    .as_ref()
                    .and_then(|c| c.1.rgb.clone())
                    .expect("checked above")
            };
        let depth = match &im.depth_file {
            Some(rel) => {
                let path = self.dir.join(rel);
                let d = read_depth_png(&path)?;
                if (d.width, d.height) != (w, h) {
                    return Err(DataError::png(
                        &path,
                        format!("depth is {}x{}, the image is {w}x{h}", d.width, d.height),
                    ));
                }
                let scale = (cam.depth_scale_m / crate::png_io::DEPTH_SCALE_M) as f32;
                let mut d = d;
                if scale != 1.0 {
                    d.metres.iter_mut().for_each(|v| *v *= scale);
                }
                Some(d)
            }
            None => None,
        };
        let annotations = self.annotations(i).map(ViewAnnotation::from).collect();
        Ok(ViewRecord {
            name: view_name(im),
            plant: im.plant.clone().unwrap_or_default(),
            split: im.split.unwrap_or(Split::Train),
            seq: im.seq.clone(),
            frame: im.frame,
            capture: im.capture,
            intrinsics: cam.intrinsics,
            pose: cam.pose,
            rgb,
            depth,
            cloud: cloud_file.map(|c| c.1.cloud),
            annotations,
        })
    }

    /// The view called `name`.
    pub fn view_by_name(&self, name: &str) -> Result<ViewRecord> {
        let i = self.index_of(name).ok_or_else(|| {
            DataError::invalid(&self.dir, "view", format!("no view named `{name}`"))
        })?;
        self.view(i)
    }
}
