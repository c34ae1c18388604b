//! The training's progress bars, or hidden ones (tests, `--quiet`).

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// Progress bars, or hidden ones.
pub struct Bars(Option<MultiProgress>);

impl Bars {
    pub fn new(show: bool) -> Self {
        Self(show.then(MultiProgress::new))
    }

    pub fn bar(&self, len: u64, msg: &str) -> ProgressBar {
        let Some(m) = &self.0 else {
            return ProgressBar::hidden();
        };
        let pb = m.add(ProgressBar::new(len));
        pb.set_style(
            ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_prefix(msg.to_string());
        pb
    }
}
