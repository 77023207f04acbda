//! The evaluation's progress on the terminal: an indicatif bar over the sequences (and one
//! over the views of each detection pass), warnings on stderr.

use indicatif::{ProgressBar, ProgressStyle};
use motdetr_data::Experiment;
use motdetr_eval::EvalObserver;
use std::path::Path;

/// [`EvalObserver`] with progress bars.
#[derive(Default)]
pub struct Progress {
    bar: Option<ProgressBar>,
}

impl Progress {
    fn start(&mut self, len: usize, template: &str) -> &ProgressBar {
        let bar = ProgressBar::new(len as u64);
        bar.set_style(ProgressStyle::with_template(template).expect("valid template"));
        self.bar.insert(bar)
    }

    fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }

    /// `eprintln!` without tearing the bar.
    fn say(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}

impl EvalObserver for Progress {
    fn started(&mut self, sequences: usize) {
        self.start(
            sequences,
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} sequences {msg}",
        );
    }

    fn repetition(&mut self, experiment: Experiment, repetition: usize, t_noise: Option<f64>) {
        if let Some(bar) = &self.bar {
            let noise = t_noise.map_or(String::new(), |t| format!(" T_noise {t}"));
            bar.set_message(format!("{experiment} r{repetition}{noise}"));
        }
    }

    fn sequence_done(&mut self, _sequence: &str) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
        }
    }

    fn warning(&mut self, message: &str) {
        self.say(&format!("warning: {message}"));
    }

    fn finished(&mut self) {
        self.finish();
    }

    fn detecting(&mut self, label: &str, views: usize) {
        let bar = self.start(
            views,
            "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} views ({per_sec}, eta {eta})",
        );
        bar.set_prefix(format!("detect {label}"));
    }

    fn view_detected(&mut self) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
        }
    }

    fn detected(&mut self, file: &Path, reused: bool) {
        self.finish();
        if reused {
            eprintln!("reusing {}", file.display());
        }
    }
}
