//! Importing the authors' real-data layout into a dataset folder
//! (`cargo xtask import --from DIR --out DATASET`).
//!
//! The authors' layout (reference notes, "Data format of their real data"):
//!
//! ```text
//! DIR/annotations.json   COCO: images {id, file_name, width, height}; annotations {id,
//!                        image_id, category_id, bbox [x, y, w, h] px, seq, track_id}
//! DIR/<...>.pcd          one organised cloud per image: x y z (camera frame) + packed rgb,
//!                        VIEWPOINT = the camera pose (camera -> robot base), WIDTH = the
//!                        image rows (either row/column convention: detected once for
//!                        the folder, or given as [`ImportOptions::pcd_layout`])
//! DIR/intrinsics.json    optional: {"fx", "fy", "cx", "cy", "width", "height"}
//! ```
//!
//! An image's PCD is, in this order: its `pcd_file` (relative to `DIR`); its `file_name`
//! when that is a `.pcd`; `<file_name without extension>.pcd`; `DIR/pcd/<stem>.pcd`. Its
//! colours come from `file_name` when that is an existing PNG, else from the PCD's `rgb`
//! (the authors take the image from the PCD). The intrinsics are, in this order: the
//! caller's ([`ImportOptions::intrinsics`]), `DIR/intrinsics.json`, or the RealSense L515's
//! 960 x 540 preset when every image is 960 x 540 (the authors' camera); anything else is an
//! error.
//!
//! Each image is one view of one capture sequence: its `seq` (or, without one, the `seq`
//! its annotations share) names the sequence, `(seq, track_id)` the tomato. The plant is
//! the image's `plant` field, or its sequence. Splits: the images' own `split` fields when
//! every image has one, else by plant as `generate` does ([`SplitPlan`]: `test_plants`
//! whole test plants, `val_fraction` of each other plant's views for val). `frame` is the
//! image's own, or its rank by image id within its sequence. Every view is a robot-path
//! view (`capture: robot_path`), in the frame [`ImportOptions::world_frame`] names
//! (default: the robot-base frame with the real limits).
//!
//! The annotations carry one class, the tomato: the source's only category, or the one named
//! `tomato` when it lists several (any other category, a crowd region or a box without area
//! is an error naming `annotations[k]`); it becomes category 1 of the dataset.
//!
//! The COCO file, the sequences, view names, PCD paths, splits and the PCD layout are
//! checked before anything is written; each view's own files (its PCD's header, size and
//! VIEWPOINT, its PNG) as it is written. A missing or inconsistent piece is an error naming
//! the file and the field (`images[3].seq`, `VIEWPOINT`, ...). The dataset is written into a
//! temporary sibling folder and renamed into place at the end, so `out` is either the
//! complete import or untouched. An existing `out` is replaced only with `overwrite`, and
//! only when it is a dataset (it holds `dataset.json`), never when it is `from` or holds it.

use crate::coco::{CocoAnnotation, CocoFile, CocoImage, SeqId, TOMATO_CATEGORY_ID};
use crate::error::{DataError, Result};
use crate::pcd::{LayoutHint, PcdLayout, read_pcd};
use crate::png_io::read_rgb_png;
use crate::replace::{checked_out, write_dir};
use crate::split::SplitPlan;
use crate::view::{CaptureKind, RgbImage, Split, ViewAnnotation, ViewRecord};
use crate::world_frame::WorldFrame;
use crate::writer::{DatasetWriter, WriterOptions, is_valid_view_name};
use motdetr_geometry::{CameraPose, Intrinsics};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// The COCO file's default name inside the authors' folder.
pub const AUTHORS_ANNOTATIONS: &str = "annotations.json";
/// The optional intrinsics file inside the authors' folder.
pub const AUTHORS_INTRINSICS: &str = "intrinsics.json";

/// How to import.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportOptions {
    /// The COCO file, relative to the source folder.
    pub annotations: PathBuf,
    /// The camera; `None`: `intrinsics.json` or the L515 preset (module docs).
    pub intrinsics: Option<Intrinsics>,
    /// The frame of the VIEWPOINT poses and the limits recorded for the dataset.
    pub world_frame: WorldFrame,
    /// Whole test plants (when the images carry no `split`).
    pub test_plants: usize,
    /// Share of each other plant's views that go to val (the paper's real data: 0.15).
    pub val_fraction: f64,
    /// Seed of the split plan.
    pub seed: u64,
    /// Replace `out` when it is an existing dataset (module docs).
    pub overwrite: bool,
    /// The dataset's name in its manifest.
    pub name: String,
    /// How every PCD maps to image pixels; `None`: detected once for the whole folder
    /// ([`detect_folder_layout`]), since one camera pipeline wrote all of its files.
    pub pcd_layout: Option<PcdLayout>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self {
            annotations: AUTHORS_ANNOTATIONS.into(),
            intrinsics: None,
            world_frame: WorldFrame::REAL_ROBOT_BASE,
            test_plants: 0,
            val_fraction: crate::split::REAL_VAL_FRACTION,
            seed: 0,
            overwrite: false,
            name: "imported".into(),
            pcd_layout: None,
        }
    }
}

/// What was imported.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSummary {
    pub views: usize,
    pub annotations: usize,
    pub plants: usize,
    pub sequences: usize,
    /// Distinct `(seq, track_id)` tomatoes.
    pub tomatoes: usize,
    /// The `file_name` of each image left out: no tomato, no `seq` and no `plant` of its
    /// own, so its sequence is unknown (give it a `seq` or `plant` to keep it).
    pub skipped_without_sequence: Vec<String>,
    /// The layout every PCD was read with, and where it came from (the option, or the
    /// file it was detected from).
    pub pcd_layout: PcdLayout,
    pub pcd_layout_from: String,
    /// Where the intrinsics came from (for the user).
    pub intrinsics_from: String,
    pub splits: BTreeMap<Split, usize>,
    /// No image has a `plant` field, so each sequence counted as its own plant. When one
    /// plant was captured in several sequences (the authors' two distances), whole "test
    /// plants" are then sequences, and the plant's other sequences may be in train / val.
    pub plants_from_sequences: bool,
}

/// One image, checked, before writing.
struct Planned<'a> {
    index: usize,
    image: &'a CocoImage,
    name: String,
    seq: SeqId,
    plant: String,
    pcd: PathBuf,
    annotations: Vec<&'a CocoAnnotation>,
}

/// Imports the authors' folder `from` into the dataset folder `out` (see the module docs).
/// `progress(done, total)` is called after each written view.
pub fn import_authors_layout(
    from: &Path,
    out: &Path,
    options: &ImportOptions,
    progress: &dyn Fn(usize, usize),
) -> Result<ImportSummary> {
    if !from.is_dir() {
        return Err(DataError::io(
            from,
            std::io::Error::new(std::io::ErrorKind::NotFound, "source folder not found"),
        ));
    }
    if !(0.0..=1.0).contains(&options.val_fraction) {
        return Err(DataError::invalid(
            from,
            "val_fraction",
            format!("{} is not in [0, 1]", options.val_fraction),
        ));
    }
    options
        .world_frame
        .limits
        .validate()
        .map_err(|e| DataError::invalid(from, "world_frame.limits", e.to_string()))?;
    let out = &checked_out(out, options.overwrite, Some(from))?;
    let coco_path = from.join(&options.annotations);
    let coco = CocoFile::read(&coco_path)?;
    if coco.images.is_empty() {
        return Err(DataError::invalid(&coco_path, "images", "no images"));
    }
    check_annotations(&coco, &coco_path)?;
    let (intrinsics, intrinsics_from) = intrinsics(from, &coco, &coco_path, options)?;
    let by_image = coco.annotations_by_image();
    let mut planned = Vec::with_capacity(coco.images.len());
    let mut names: HashMap<String, usize> = HashMap::new();
    let mut skipped = Vec::new();
    for (i, image) in coco.images.iter().enumerate() {
        let at = |field: &str| format!("images[{i}].{field}");
        if (image.width, image.height) != (intrinsics.width(), intrinsics.height()) {
            return Err(DataError::invalid(
                &coco_path,
                at("width"),
                format!(
                    "image {} is {}x{}, the intrinsics ({intrinsics_from}) {}x{}",
                    image.file_name,
                    image.width,
                    image.height,
                    intrinsics.width(),
                    intrinsics.height()
                ),
            ));
        }
        let annotations: Vec<&CocoAnnotation> =
            by_image[i].iter().map(|&k| &coco.annotations[k]).collect();
        let seq = image_seq(i, image, &by_image[i], &coco.annotations, &coco_path)?;
        let plant = match (&image.plant, &seq) {
            (Some(p), _) => p.clone(),
            (None, Some(s)) => s.to_string(),
            // An image without tomatoes carries no `seq` in the authors' format (it is an
            // annotation field): its sequence cannot be known, and guessing it from its
            // neighbours' ids could put it in the wrong one. It is left out and counted.
            (None, None) if annotations.is_empty() => {
                skipped.push(image.file_name.clone());
                continue;
            }
            (None, None) => {
                return Err(DataError::invalid(
                    &coco_path,
                    at("seq"),
                    format!(
                        "image {} has no `seq`, no annotation carrying one and no `plant`: its \
                         plant and sequence are unknown",
                        image.file_name
                    ),
                ));
            }
        };
        let seq = seq.unwrap_or_else(|| SeqId::Str(plant.clone()));
        let name = view_name(&image.file_name);
        // Compared without case: on macOS' and Windows' file systems `rgb/A.png` and
        // `rgb/a.png` are one file, so one view's files would overwrite the other's.
        if let Some(j) = names.insert(name.to_ascii_lowercase(), i) {
            return Err(DataError::invalid(
                &coco_path,
                at("file_name"),
                format!(
                    "view name `{name}` (from `{}`) is also images[{j}]'s: file names must \
                     differ in more than their folders, their case and characters outside \
                     [A-Za-z0-9_.-]",
                    image.file_name
                ),
            ));
        }
        let pcd = find_pcd(from, image).ok_or_else(|| {
            let tried: Vec<String> = pcd_candidates(from, image)
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            DataError::invalid(
                &coco_path,
                at("file_name"),
                format!(
                    "no point cloud for image {}: none of {} exists",
                    image.file_name,
                    tried.join(", ")
                ),
            )
        })?;
        planned.push(Planned {
            index: i,
            image,
            name,
            seq,
            plant,
            pcd,
            annotations,
        });
    }
    if planned.is_empty() {
        return Err(DataError::invalid(
            &coco_path,
            "images",
            format!(
                "none of the {} images has a known sequence (no tomato, no `seq`, no `plant`)",
                coco.images.len()
            ),
        ));
    }
    let splits = plan_splits(&planned, &coco_path, options)?;
    let (pcd_layout, pcd_layout_from) = match options.pcd_layout {
        Some(layout) => (layout, "the pcd_layout option".to_string()),
        None => detect_folder_layout(&planned, &intrinsics)?,
    };
    let frames = frames(&planned);

    // Written into a temporary sibling, then moved into place.
    let mut writer_options = WriterOptions::new(options.name.clone());
    writer_options.description = Some(format!(
        "imported from the authors' layout: {} images of {}",
        coco.images.len(),
        coco_path.display()
    ));
    writer_options.world_frame = Some(options.world_frame);
    write_dir(out, "importing", |tmp| -> Result<ImportSummary> {
        let writer = DatasetWriter::create(tmp, writer_options)?;
        let mut tomatoes = std::collections::HashSet::new();
        let mut annotations = 0;
        for (k, p) in planned.iter().enumerate() {
            let record = view_record(from, p, &intrinsics, pcd_layout, splits[k], frames[k])?;
            for a in &record.annotations {
                tomatoes.insert((a.seq.clone(), a.track_id));
            }
            annotations += record.annotations.len();
            writer.add_view(&record).map_err(|e| match e {
                // The writer names the view; say which image it came from too.
                DataError::Invalid { field, message, .. } => DataError::invalid(
                    &coco_path,
                    format!("images[{}] ({}): {field}", p.index, p.image.file_name),
                    message,
                ),
                other => other,
            })?;
            progress(k + 1, planned.len());
        }
        let manifest = writer.finish()?;
        Ok(ImportSummary {
            views: manifest.num_views,
            annotations,
            plants: manifest.plants.len(),
            sequences: planned
                .iter()
                .map(|p| &p.seq)
                .collect::<std::collections::HashSet<_>>()
                .len(),
            tomatoes: tomatoes.len(),
            skipped_without_sequence: skipped.clone(),
            pcd_layout,
            pcd_layout_from: pcd_layout_from.clone(),
            intrinsics_from: intrinsics_from.clone(),
            splits: manifest.splits,
            plants_from_sequences: planned.iter().all(|p| p.image.plant.is_none()),
        })
    })
}

/// The source's tomato category (module docs), and every annotation checked against the
/// dataset's rules, named by its index in the COCO file.
fn check_annotations(coco: &CocoFile, coco_path: &Path) -> Result<()> {
    let tomato = match coco.categories.as_slice() {
        [] => coco.annotations.first().map(|a| a.category_id),
        [only] => Some(only.id),
        several => Some(
            several
                .iter()
                .find(|c| c.name.eq_ignore_ascii_case("tomato"))
                .ok_or_else(|| {
                    DataError::invalid(
                        coco_path,
                        "categories",
                        format!(
                            "{} categories and none named `tomato`: a dataset holds one class, \
                             the tomato",
                            several.len()
                        ),
                    )
                })?
                .id,
        ),
    };
    for (k, a) in coco.annotations.iter().enumerate() {
        let field = |f: &str| format!("annotations[{k}].{f}");
        if Some(a.category_id) != tomato {
            return Err(DataError::invalid(
                coco_path,
                field("category_id"),
                format!(
                    "{} is not the tomato category ({}): a dataset holds one class, so remove \
                     the other classes' annotations",
                    a.category_id,
                    tomato.expect("an annotation exists")
                ),
            ));
        }
        if a.iscrowd != 0 {
            return Err(DataError::invalid(
                coco_path,
                field("iscrowd"),
                format!(
                    "{}: crowd regions are not tomatoes with an identity, and a dataset has \
                     none",
                    a.iscrowd
                ),
            ));
        }
        if !a.bbox_xywh().is_valid() {
            return Err(DataError::invalid(
                coco_path,
                field("bbox"),
                format!("{:?} has no area", a.bbox),
            ));
        }
    }
    Ok(())
}

/// The camera of the import (module docs) and where it came from.
fn intrinsics(
    from: &Path,
    coco: &CocoFile,
    coco_path: &Path,
    options: &ImportOptions,
) -> Result<(Intrinsics, String)> {
    if let Some(k) = options.intrinsics {
        return Ok((k, "given".into()));
    }
    let file = from.join(AUTHORS_INTRINSICS);
    if file.is_file() {
        let bytes = crate::atomic::read_bytes(&file)?;
        let k: Intrinsics =
            serde_json::from_slice(&bytes).map_err(|e| DataError::json(&file, e))?;
        return Ok((k, file.display().to_string()));
    }
    let l515 = Intrinsics::realsense_l515_960x540();
    match coco
        .images
        .iter()
        .position(|im| (im.width, im.height) != (l515.width(), l515.height()))
    {
        None => Ok((l515, "the RealSense L515 960 x 540 preset".into())),
        Some(i) => Err(DataError::invalid(
            coco_path,
            format!("images[{i}].width"),
            format!(
                "image {} is {}x{}, not the L515's 960x540, and {} is missing: give the \
                 camera's intrinsics",
                coco.images[i].file_name,
                coco.images[i].width,
                coco.images[i].height,
                file.display()
            ),
        )),
    }
}

/// The capture sequence of image `i`: its own `seq`, which its annotations must share, or
/// the one its annotations share; `None` when neither the image nor an annotation has one.
fn image_seq(
    i: usize,
    image: &CocoImage,
    annotation_indices: &[usize],
    annotations: &[CocoAnnotation],
    coco_path: &Path,
) -> Result<Option<SeqId>> {
    let mut seq = image.seq.clone().map(|s| (s, format!("images[{i}].seq")));
    for &k in annotation_indices {
        let a = &annotations[k];
        match &seq {
            None => seq = Some((a.seq.clone(), format!("annotations[{k}].seq"))),
            Some((s, from)) if *s != a.seq => {
                return Err(DataError::invalid(
                    coco_path,
                    format!("annotations[{k}].seq"),
                    format!(
                        "`{}` on image {} (id {}), whose sequence is `{s}` ({from}): one \
                         image belongs to one sequence",
                        a.seq, image.file_name, image.id
                    ),
                ));
            }
            Some(_) => {}
        }
    }
    Ok(seq.map(|(s, _)| s))
}

/// The view name of an image: its file stem, with characters outside `[A-Za-z0-9_.-]` as `_`.
fn view_name(file_name: &str) -> String {
    let stem = Path::new(file_name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut name: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if !is_valid_view_name(&name) {
        name = format!("v{name}");
    }
    name
}

fn pcd_candidates(from: &Path, image: &CocoImage) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Some(p) = &image.pcd_file {
        out.push(from.join(p));
    }
    let file = Path::new(&image.file_name);
    if file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pcd"))
    {
        out.push(from.join(file));
    } else {
        out.push(from.join(file.with_extension("pcd")));
    }
    if let Some(stem) = file.file_stem() {
        let mut name = stem.to_os_string();
        name.push(".pcd");
        out.push(from.join("pcd").join(name));
    }
    out
}

fn find_pcd(from: &Path, image: &CocoImage) -> Option<PathBuf> {
    pcd_candidates(from, image)
        .into_iter()
        .find(|p| p.is_file())
}

/// Each planned view's split (module docs).
fn plan_splits(
    planned: &[Planned<'_>],
    coco_path: &Path,
    options: &ImportOptions,
) -> Result<Vec<Split>> {
    let with_split = planned.iter().filter(|p| p.image.split.is_some()).count();
    if with_split == planned.len() {
        return Ok(planned
            .iter()
            .map(|p| p.image.split.expect("counted"))
            .collect());
    }
    if with_split > 0 {
        let p = planned
            .iter()
            .find(|p| p.image.split.is_none())
            .expect("some lack one");
        return Err(DataError::invalid(
            coco_path,
            format!("images[{}].split", p.index),
            format!(
                "missing on image {} while {with_split} other images have one: give every \
                 image its split, or none (then the split is by plant)",
                p.image.file_name
            ),
        ));
    }
    let mut plants: Vec<String> = planned.iter().map(|p| p.plant.clone()).collect();
    plants.sort();
    plants.dedup();
    if options.test_plants > plants.len() {
        return Err(DataError::invalid(
            coco_path,
            "test_plants",
            format!(
                "{} test plants but only {} plants",
                options.test_plants,
                plants.len()
            ),
        ));
    }
    let plan = SplitPlan::random(
        &plants,
        options.test_plants,
        options.val_fraction,
        options.seed,
    );
    // The plan gives each plant's n views their splits in view order (by image id).
    let mut per_plant: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (k, p) in planned.iter().enumerate() {
        per_plant.entry(&p.plant).or_default().push(k);
    }
    let mut out = vec![Split::Train; planned.len()];
    for (plant, mut ks) in per_plant {
        ks.sort_by_key(|&k| planned[k].image.id);
        for (k, s) in ks.iter().zip(plan.splits_for_plant(plant, ks.len())) {
            out[*k] = s;
        }
    }
    Ok(out)
}

/// Each planned view's frame index: the image's own, or its rank by image id in its
/// sequence.
fn frames(planned: &[Planned<'_>]) -> Vec<u32> {
    let mut per_seq: HashMap<&SeqId, Vec<usize>> = HashMap::new();
    for (k, p) in planned.iter().enumerate() {
        per_seq.entry(&p.seq).or_default().push(k);
    }
    let mut out = vec![0; planned.len()];
    for ks in per_seq.values_mut() {
        ks.sort_by_key(|&k| planned[k].image.id);
        for (rank, &k) in ks.iter().enumerate() {
            out[k] = planned[k].image.frame.unwrap_or(rank as u32);
        }
    }
    out
}

/// How many clouds [`detect_folder_layout`] reads.
const LAYOUT_SAMPLE: usize = 16;

/// The PCD layout of the whole folder: detected ([`LayoutHint::Auto`]) on up to
/// [`LAYOUT_SAMPLE`] clouds spread over the images, and taken from the one with the most
/// valid points. Per-file detection compares neighbour distances, which a nearly empty
/// cloud (a view of little but the background, or of a thin stem) cannot decide; read with
/// the wrong layout, such a view would be silently transposed.
fn detect_folder_layout(
    planned: &[Planned<'_>],
    intrinsics: &Intrinsics,
) -> Result<(PcdLayout, String)> {
    let hint = LayoutHint::Auto {
        image_width: intrinsics.width(),
        image_height: intrinsics.height(),
    };
    let step = planned.len().div_ceil(LAYOUT_SAMPLE).max(1);
    let mut best: Option<(usize, PcdLayout, &Path)> = None;
    for p in planned.iter().step_by(step) {
        let pcd = read_pcd(&p.pcd, hint)?;
        let valid = pcd.cloud.num_valid();
        if best.is_none_or(|(v, _, _)| valid > v) {
            best = Some((valid, pcd.layout, &p.pcd));
        }
    }
    let (_, layout, path) = best.expect("at least one image is planned");
    Ok((layout, format!("detected on {}", path.display())))
}

/// Reads one planned view's PCD (and PNG) into a record.
fn view_record(
    from: &Path,
    p: &Planned<'_>,
    intrinsics: &Intrinsics,
    layout: PcdLayout,
    split: Split,
    frame: u32,
) -> Result<ViewRecord> {
    let (w, h) = (intrinsics.width(), intrinsics.height());
    let pcd = read_pcd(&p.pcd, LayoutHint::Explicit(layout))?;
    if (pcd.cloud.width(), pcd.cloud.height()) != (w as usize, h as usize) {
        return Err(DataError::pcd(
            &p.pcd,
            "WIDTH",
            format!(
                "cloud is {}x{} in image orientation, image {} is {w}x{h}",
                pcd.cloud.width(),
                pcd.cloud.height(),
                p.image.file_name
            ),
        ));
    }
    // PCL writes the identity when a cloud has no pose: a camera at the robot base's origin
    // looking along its x axis is no real viewpoint, and every point would land in the
    // wrong place.
    if pcd.viewpoint == [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] {
        return Err(DataError::pcd(
            &p.pcd,
            "VIEWPOINT",
            "is the identity (PCL's default when no pose was written): the file carries no \
             camera pose",
        ));
    }
    let pose = CameraPose::from_viewpoint(pcd.viewpoint)
        .map_err(|e| DataError::pcd(&p.pcd, "VIEWPOINT", e.to_string()))?;
    let png = from.join(&p.image.file_name);
    let is_png = Path::new(&p.image.file_name)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    let rgb: RgbImage = if is_png && png.is_file() {
        let rgb = read_rgb_png(&png)?;
        if (rgb.width, rgb.height) != (w, h) {
            return Err(DataError::png(
                &png,
                format!(
                    "image is {}x{}, the COCO entry says {w}x{h}",
                    rgb.width, rgb.height
                ),
            ));
        }
        rgb
    } else {
        pcd.rgb.clone().ok_or_else(|| match &pcd.rgb_unreadable {
            Some(why) => DataError::pcd(
                &p.pcd,
                "rgb",
                format!(
                    "{why}, and image {} is not an existing PNG: the view has no colours",
                    p.image.file_name
                ),
            ),
            None => DataError::pcd(
                &p.pcd,
                "FIELDS",
                format!(
                    "no rgb field, and image {} is not an existing PNG: the view has no colours",
                    p.image.file_name
                ),
            ),
        })?
    };
    // The source's tomato category (checked in `check_annotations`) is the dataset's.
    let annotations = p
        .annotations
        .iter()
        .map(|&a| ViewAnnotation {
            category_id: TOMATO_CATEGORY_ID,
            ..ViewAnnotation::from(a)
        })
        .collect();
    Ok(ViewRecord {
        name: p.name.clone(),
        plant: p.plant.clone(),
        split,
        seq: Some(p.seq.clone()),
        frame: Some(frame),
        capture: Some(CaptureKind::RobotPath),
        intrinsics: *intrinsics,
        pose,
        rgb,
        depth: None,
        cloud: Some(pcd.cloud),
        annotations,
    })
}
