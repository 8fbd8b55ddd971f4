//! Progress bars for the long routing stages (the heuristic's iterations, fleet sizing), drawn on
//! stderr with an ETA, and only when stderr is a terminal: in tests, pipes and redirected runs a
//! [`Progress`] is a no-op (nothing is drawn, nothing is written). The numerics never read it back.

use std::io::IsTerminal;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A bar on stderr, or nothing when stderr is not a terminal.
#[derive(Debug)]
pub struct Progress(Option<ProgressBar>);

impl Progress {
    /// A bar of `len` steps with `prefix` in front (no-op unless stderr is a terminal and `enabled`).
    pub fn bar(enabled: bool, len: u64, prefix: &str) -> Self {
        if !enabled || !std::io::stderr().is_terminal() {
            return Progress(None);
        }
        let b = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr_with_hz(4));
        b.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} {elapsed} elapsed, ~{eta} left")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.set_prefix(prefix.to_string());
        Progress(Some(b))
    }

    /// A spinner (no known length) with `prefix`, redrawn every 250 ms with the elapsed time; the
    /// message carries what is known of the time left.
    pub fn spinner(enabled: bool, prefix: &str) -> Self {
        if !enabled || !std::io::stderr().is_terminal() {
            return Progress(None);
        }
        let b = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr_with_hz(4));
        b.set_style(
            ProgressStyle::with_template("{prefix} {spinner} {msg} ({elapsed} elapsed)")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        b.set_prefix(prefix.to_string());
        b.enable_steady_tick(Duration::from_millis(250));
        Progress(Some(b))
    }

    /// A bar that draws nothing.
    pub fn none() -> Self {
        Progress(None)
    }

    /// Whether anything is drawn.
    pub fn is_drawn(&self) -> bool {
        self.0.is_some()
    }

    pub fn inc(&self, k: u64) {
        if let Some(b) = &self.0 {
            b.inc(k);
        }
    }

    /// Sets the message; `f` is only called when a bar is drawn (no formatting cost otherwise).
    pub fn message(&self, f: impl FnOnce() -> String) {
        if let Some(b) = &self.0 {
            b.set_message(f());
        }
    }
}

impl Drop for Progress {
    /// Clears the bar from the terminal (results are printed on stdout or saved, never in the bar).
    fn drop(&mut self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_is_drawn_when_disabled_or_stderr_is_not_a_terminal() {
        assert!(!Progress::bar(false, 10, "x").is_drawn());
        assert!(!Progress::spinner(false, "x").is_drawn());
        // under `cargo test` stderr is captured or piped, never this process's terminal
        let drawn = Progress::bar(true, 10, "x").is_drawn();
        assert_eq!(drawn, std::io::stderr().is_terminal());
    }
}
