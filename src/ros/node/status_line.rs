//! The one-line live status on the terminal.

use std::io::{IsTerminal, Write};
use std::time::Instant;

/// Clears the live status line on a terminal before a message.
pub(super) fn clear_line() -> &'static str {
    if std::io::stderr().is_terminal() {
        "\r\x1b[2K"
    } else {
        ""
    }
}

/// The one-line live status on a terminal (a plain line every 10 s otherwise).
pub(super) struct StatusLine {
    enabled: bool,
    tty: bool,
    last: Option<Instant>,
}

impl StatusLine {
    pub fn new(enabled: bool) -> Self {
        Self {
            enabled,
            tty: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        sim_time: f64,
        speed: f64,
        w: &crate::analysis::WindowStats,
        rtf: f64,
        bag: Option<u64>,
        overruns: u64,
        refused: u64,
    ) {
        let every = if self.tty { 0.25 } else { 10.0 };
        if !self.enabled || self.last.is_some_and(|t| t.elapsed().as_secs_f64() < every) {
            return;
        }
        self.last = Some(Instant::now());
        let bag = bag.map_or("off".to_string(), |b| format!("{:.1} MB", b as f64 / 1e6));
        let line = format!(
            "t {sim_time:8.2} s | V {speed:6.2} m/s | Q max {:6.1} min {:6.1} eff {:5.2} kN | {rtf:6.1}x real time | bag {bag} | overruns {overruns} | refused {refused}",
            w.max / 1e3,
            w.min / 1e3,
            w.effective / 1e3
        );
        let mut err = std::io::stderr().lock();
        if self.tty {
            let _ = write!(err, "\r\x1b[2K{line}");
        } else {
            let _ = writeln!(err, "{line}");
        }
        let _ = err.flush();
    }

    pub fn finish(&self) {
        if self.enabled && self.tty {
            eprintln!();
        }
    }
}
