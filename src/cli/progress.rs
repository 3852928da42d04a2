//! Progress of the long commands on stderr: an `indicatif` bar when stderr is a terminal; otherwise the
//! plain lines each command prints (one per call of [`ProgressDisplay::line`]), so a log or a pipe gets readable
//! lines and tests can read them.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// One command's progress display.
pub(crate) struct ProgressDisplay {
    bar: Option<ProgressBar>,
}

impl ProgressDisplay {
    /// A display of `total` steps. On a terminal, `template` is the bar's `indicatif` template (its
    /// `{msg}` is what [`ProgressDisplay::set`] shows, `{prefix}` the `prefix`).
    pub fn new(total: usize, prefix: &str, template: &str) -> ProgressDisplay {
        let bar = std::io::stderr().is_terminal().then(|| {
            let style = ProgressStyle::with_template(template)
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("#>.");
            let bar = ProgressBar::new(total as u64).with_style(style);
            bar.set_prefix(prefix.to_string());
            bar
        });
        ProgressDisplay { bar }
    }

    /// On a terminal: the bar at `done` steps, showing `message`.
    pub fn set(&self, done: usize, message: String) {
        if let Some(bar) = &self.bar {
            bar.set_message(message);
            bar.set_position(done as u64);
        }
    }

    /// Off a terminal: `line` on stderr.
    pub fn line(&self, line: &str) {
        if self.bar.is_none() {
            eprintln!("{line}");
        }
    }

    /// Leaves the bar as it is, on its own line.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

impl Drop for ProgressDisplay {
    fn drop(&mut self) {
        if let Some(bar) = &self.bar {
            if !bar.is_finished() {
                bar.abandon();
            }
        }
    }
}
