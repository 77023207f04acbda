//! Progress of an evaluation, told to whoever runs it: a command line draws progress bars,
//! a test counts, a robot program logs. Every method has an empty default, so an observer
//! implements only what it shows; [`Quiet`] shows nothing.

use motdetr_data::Experiment;

/// Callbacks of [`crate::evaluate`] (and, with the `model` feature, of
/// [`crate::detect::detect_test_views`]). `Send` because sequences are tracked on worker
/// threads: [`EvalObserver::sequence_done`] is called from them (one at a time, in the order
/// the sequences finish).
pub trait EvalObserver: Send {
    /// Before the first sequence: how many sequence runs the whole evaluation makes (every
    /// experiment, repetition and noise level; each runs every method).
    fn started(&mut self, _sequences: usize) {}
    /// A repetition begins; `t_noise` is `None` for the clean run.
    fn repetition(&mut self, _experiment: Experiment, _repetition: usize, _t_noise: Option<f64>) {}
    /// One sequence was tracked by every method and scored.
    fn sequence_done(&mut self, _sequence: &str) {}
    /// Something the caller should see but that does not stop the evaluation (an experiment
    /// without test views, skipped).
    fn warning(&mut self, _message: &str) {}
    /// Every sequence is done (the report is being assembled).
    fn finished(&mut self) {}
    /// A detection pass begins: `label` over `views` views.
    fn detecting(&mut self, _label: &str, _views: usize) {}
    /// One view of the pass is done.
    fn view_detected(&mut self) {}
    /// The pass is done, or was not needed (`reused`: an up-to-date file was read instead).
    fn detected(&mut self, _file: &std::path::Path, _reused: bool) {}
}

/// An observer that shows nothing.
pub struct Quiet;
impl EvalObserver for Quiet {}
