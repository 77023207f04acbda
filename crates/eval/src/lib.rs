//! The MOT-DETR evaluation engine: detect -> position -> track -> score -> tables, as a
//! library, so a program other than the runner (a robot, a notebook's helper, a test) can
//! run the paper's experiments or the online system.
//!
//! Two entry points:
//! * **batch**: [`evaluate`] draws the paper's sequences from a test dataset (Real-Sort,
//!   Real-Random, Synthetic-Random; seeded repetitions), looks every frame up in per-view
//!   detection sets ([`ViewDetections`]), runs every table row ([`methods`]: MOT-DETR per
//!   set, Hybrid, SORT and 3D position on the first 3D set) on every sequence, once clean
//!   and once per camera-pose noise level, and scores HOTA / CLEAR MOT / Identity and the 3D
//!   map. It computes and writes nothing; [`write_report`] writes the tables and TrackEval
//!   folders, and progress goes to an [`EvalObserver`].
//! * **online**: [`Pipeline::process`] takes one RGB-D view at a time through a detector
//!   ([`ViewDetector`]), the same per-view rules ([`Preparation`]: score floor, depth boxes,
//!   positions from the depth; the centre shift) and a tracker, and keeps its 3D map.
//!
//! Around them: the per-view detections file ([`detections`]), positions and depth box
//! refinement over a view or a file ([`locate`]), the oracle detector from the ground
//! truth ([`oracle`]), a file's COCO detection accuracy ([`detection_ap`], the paper's
//! Table 2 mAP), the embedding separation check ([`embedding`]), pose noise
//! ([`noise`]), the tables with their letter groups ([`table`], [`pose_noise_table`]) and
//! the HOTA-vs-alpha data ([`hota_alpha`]), and an output folder replaced only when it is
//! the program's own ([`out_folder`]).
//!
//! The `model` feature (on by default) adds [`detect`]: a trained network as a detector, for
//! a detections file or the online pipeline. Without it the crate builds without Burn. The
//! `rerun` feature (off by default) adds [`recording`]: a row replayed over a drawn sequence,
//! or a tracker over a detections file, as a Rerun recording (`motdetr_viz::recording`).
//!
//! ```no_run
//! use motdetr_eval::{Options, Quiet, ViewDetections, evaluate, write_report};
//! use std::path::Path;
//!
//! let detections = vec![ViewDetections::read(Path::new("det3d.json"))?];
//! let mut options = Options::new("data/test", detections);
//! options.reps = 2;
//! let report = evaluate(&options, &mut Quiet)?;
//! for (experiment, method, hota) in report.mean_hota() {
//!     println!("{experiment} {method}: HOTA {hota:.2}");
//! }
//! write_report(&report, Path::new("eval-out"))?;
//! # Ok::<(), motdetr_eval::EvalError>(())
//! ```

pub mod columns;
#[cfg(feature = "model")]
pub mod detect;
pub mod detection_ap;
pub mod detections;
pub mod embedding;
pub mod error;
pub mod evaluate;
pub mod frames;
pub mod hota_alpha;
pub mod io;
pub mod locate;
pub mod methods;
pub mod noise;
pub mod observer;
pub mod options;
pub mod oracle;
pub mod out_folder;
pub mod pipeline;
pub mod pose_noise_table;
pub mod prepare;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod repetition;
pub mod report;
pub mod settings;
pub mod table;

pub use columns::ExperimentResults;
pub use detection_ap::detection_accuracy;
pub use detections::{Input, Network, ViewDetection, ViewDetections};
pub use error::EvalError;
pub use evaluate::{DrawnExperiment, evaluate};
pub use locate::{LocateCounts, Locator, ViewDepth};
pub use methods::{Method, TrackerSettings};
pub use observer::{EvalObserver, Quiet};
pub use options::{ExperimentChoice, Options, Positions};
pub use oracle::oracle_detections;
pub use pipeline::{FrameResult, Pipeline, Replay, ViewDetector, detector_fn, replay};
pub use prepare::{Preparation, prepare_detections};
pub use repetition::{MapScore, MethodResult, RepResult, SequenceTracks};
pub use report::{Report, write_report};
pub use settings::{ChosenSettings, SettingsFile};
