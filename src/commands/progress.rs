//! A progress bar with ETA on stderr, only when stderr is a terminal and not `--quiet`.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

use super::session::Reporter;
use crate::terminal::note;

/// Shows training progress.
pub struct Bar {
    bar: Option<ProgressBar>,
    quiet: bool,
}

impl Bar {
    /// A bar for `total` iterations, hidden when quiet or not on a terminal.
    pub fn new(total: u32, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::new(total as u64);
            let style = ProgressStyle::with_template("{bar:40} {pos}/{len} it  {msg}  ETA {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar());
            b.set_style(style);
            b
        });
        Self { bar, quiet }
    }

    /// `done` of `total` steps, naming the last one finished (an identification's candidate and
    /// fold).
    pub fn step(&self, done: u32, total: u32, what: &str) {
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
            b.set_message(what.to_string());
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Reporter for Bar {
    fn progress(&self, done: u32, total: u32, best: f64) {
        if let Some(b) = &self.bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
            b.set_message(format!("best {best:.6}"));
        }
    }

    /// A line above the bar, or on stderr without one; nothing when quiet.
    fn note(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None if !self.quiet => note!("{line}"),
            None => {}
        }
    }
}
