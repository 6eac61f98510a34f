//! Progress and time: the caller's [`Observer`] supplies the clock and
//! receives progress (it can cancel by returning an error), so the library
//! reads no clock and runs the same natively and in a Web Worker.

use crate::error::Result;

/// A pipeline stage, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Decoding the photo and reading its metadata.
    Decode,
    /// Network passes over the query views (global descriptor + keypoints).
    Features,
    /// Global retrieval.
    Global,
    /// Reranking of the retrieved tiles.
    Rerank,
    /// Pooled PnP.
    Pnp,
}

/// Progress of one stage: `done` of `total` units.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Progress {
    /// The stage.
    pub stage: Stage,
    /// Units done.
    pub done: usize,
    /// Units in the stage.
    pub total: usize,
    /// Milliseconds since the run started.
    pub elapsed_ms: f64,
}

/// The caller's clock and progress sink.
pub trait Observer {
    /// Milliseconds on a monotonic clock (any origin).
    fn now_ms(&mut self) -> f64;
    /// Receives progress; an `Err` cancels the run with that error.
    fn progress(&mut self, _progress: Progress) -> Result<()> {
        Ok(())
    }
}

/// An observer with no clock (timings read 0) and no progress.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Observer for Silent {
    fn now_ms(&mut self) -> f64 {
        0.0
    }
}

/// The run's clock: laps for the stage timings, progress with the time
/// since the start.
pub(super) struct Clock<'a> {
    pub(super) obs: &'a mut dyn Observer,
    pub(super) start: f64,
    last: f64,
}

impl<'a> Clock<'a> {
    /// A clock started now on `obs`.
    pub(super) fn start(obs: &'a mut dyn Observer) -> Self {
        let start = obs.now_ms();
        Clock { obs, start, last: start }
    }

    /// Milliseconds since the previous lap (or the start).
    pub(super) fn lap(&mut self) -> f64 {
        let now = self.obs.now_ms();
        let d = now - self.last;
        self.last = now;
        d
    }

    /// Reports `done` of `total` units of `stage` to the observer.
    ///
    /// # Errors
    /// The observer's cancel.
    pub(super) fn report(&mut self, stage: Stage, done: usize, total: usize) -> Result<()> {
        let elapsed_ms = self.obs.now_ms() - self.start;
        self.obs.progress(Progress { stage, done, total, elapsed_ms })
    }
}
