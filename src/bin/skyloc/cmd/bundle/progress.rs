//! Build progress on stderr.

use std::io::IsTerminal;
use std::time::Instant;

use skyloc::region::build::BuildProgress;

/// Build progress on stderr: one line redrawn in place on a terminal
/// (tiles done / planned, rate, ETA), plain lines every 10 % otherwise.
pub(super) struct ProgressLine {
    total: usize,
    start: Instant,
    tty: bool,
    last_decile: usize,
    last_draw: Option<Instant>,
}

impl ProgressLine {
    pub(super) fn new(total: usize) -> Self {
        let tty = std::io::stderr().is_terminal();
        ProgressLine { total, start: Instant::now(), tty, last_decile: 0, last_draw: None }
    }

    pub(super) fn update(&mut self, p: &BuildProgress) {
        let secs = self.start.elapsed().as_secs_f64();
        let rate = p.done as f64 / secs.max(1e-9);
        let eta = (self.total.saturating_sub(p.done)) as f64 / rate.max(1e-9);
        let line = format!(
            "tiles {}/{} ({:.1} tiles/s, ETA {}) {}",
            p.done,
            self.total,
            rate,
            clock(eta),
            p.image
        );
        if self.tty {
            if self.last_draw.is_none_or(|t| t.elapsed().as_millis() >= 100) || p.done == self.total
            {
                eprint!("\r\x1b[2K{line}");
                self.last_draw = Some(Instant::now());
            }
        } else {
            let decile = p.done * 10 / self.total.max(1);
            if decile > self.last_decile {
                self.last_decile = decile;
                eprintln!("{line}");
            }
        }
    }

    pub(super) fn finish(&self) {
        if self.tty && self.last_draw.is_some() {
            eprintln!();
        }
    }
}

/// `secs` as `m:ss` (or `h:mm:ss`).
fn clock(secs: f64) -> String {
    let s = secs.clamp(0.0, 1e7).round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}
