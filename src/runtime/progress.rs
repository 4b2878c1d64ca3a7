//! The progress bar of `iziman run`: only on a terminal, only once a run has lasted a second,
//! never with `--quiet`. Fed with every committed frame, in one process or from the launcher's
//! journal.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar over the steps of a walk.
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
    start: Instant,
    visible: bool,
    enabled: bool,
}

impl Progress {
    /// A bar for a walk of `steps` steps; hidden unless `enabled` and stderr is a terminal.
    pub fn new(steps: usize, enabled: bool) -> Self {
        let bar = ProgressBar::with_draw_target(Some(steps as u64), ProgressDrawTarget::hidden());
        if let Ok(style) = ProgressStyle::with_template("{elapsed:>4} [{bar:30}] step {pos}/{len}  {msg}") {
            bar.set_style(style.progress_chars("=> "));
        }
        Self { bar, start: Instant::now(), visible: false, enabled: enabled && std::io::stderr().is_terminal() }
    }

    /// One more committed frame, in step `step` (0 outside steps).
    pub fn frame(&mut self, step: u32, frames: usize) {
        if self.enabled && !self.visible && self.start.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.visible = true;
        }
        if step > 0 {
            self.bar.set_position(step.saturating_sub(1) as u64);
        }
        self.bar.set_message(format!("{frames} frames"));
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
