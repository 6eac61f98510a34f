//! Work handed to helpers that run beside the caller — in the page, other
//! Web Workers with their own WebAssembly instance and model — and awaited.
//!
//! The pipeline's two wide stages, the network passes of a view's crops and
//! the rerank of the retrieved tiles, are lists of independent items. With an
//! [`Offload`] whose [`Offload::helpers`] is `h > 0`, item `i` goes to the
//! helpers unless `i` is a multiple of `h + 1` ([`is_offloaded`]); the caller
//! computes the rest meanwhile and then awaits the helpers' results. Jobs and
//! results are bytes ([`super::codec`]) that carry floats by their bits, and a
//! helper runs the caller's own code on them, so every item's result — and so
//! the fix — is the same whoever computed it. A batch the helpers fail (a
//! helper that died, a model that differs) is computed by the caller.

use std::future::Future;
use std::pin::{pin, Pin};
use std::task::{Context, Poll, Waker};

use crate::error::Result;

/// What an offloaded job computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobKind {
    /// One network pass on a normalized input: global and local features.
    NetworkPass,
    /// One retrieved tile reranked against the views that may match it.
    TileScore,
}

impl JobKind {
    /// The kind's name on the wire.
    pub fn name(self) -> &'static str {
        match self {
            JobKind::NetworkPass => "network",
            JobKind::TileScore => "score",
        }
    }

    /// The kind of a wire name.
    pub fn from_name(name: &str) -> Option<JobKind> {
        match name {
            "network" => Some(JobKind::NetworkPass),
            "score" => Some(JobKind::TileScore),
            _ => None,
        }
    }
}

/// The helpers' answer to one batch: one result per job, in the jobs' order.
pub type OffloadFuture<'a> = Pin<Box<dyn Future<Output = Result<Vec<Vec<u8>>>> + 'a>>;

/// Helpers that compute jobs beside the caller.
pub trait Offload {
    /// Helpers ready to take jobs now; 0: the caller computes everything.
    fn helpers(&self) -> usize;

    /// Starts `jobs` of `kind`, which share `context`, on the helpers (they
    /// are under way when this returns) and gives the future of their
    /// results.
    fn submit(&self, kind: JobKind, context: Vec<u8>, jobs: Vec<Vec<u8>>) -> OffloadFuture<'_>;
}

/// Whether item `i` goes to the helpers when `helpers` are ready: every
/// item but each `(helpers + 1)`-th, so the caller keeps an equal share and
/// neighbouring items (tiles of similar rank, crops of one view) spread.
pub fn is_offloaded(i: usize, helpers: usize) -> bool {
    helpers > 0 && !i.is_multiple_of(helpers + 1)
}

/// Runs `future` to completion on the calling thread.
///
/// For the pipeline's futures when nothing they await waits on another
/// thread: a run without an [`Offload`], or with one that answers at once.
/// A future that stays pending is polled again in a spin loop.
pub fn block_on<F: Future>(future: F) -> F::Output {
    let mut future = pin!(future);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = future.as_mut().poll(&mut cx) {
            return v;
        }
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_caller_keeps_one_item_in_helpers_plus_one() {
        let out = |h| (0..9).filter(|&i| is_offloaded(i, h)).collect::<Vec<_>>();
        assert_eq!(out(0), Vec::<usize>::new());
        assert_eq!(out(1), vec![1, 3, 5, 7]);
        assert_eq!(out(2), vec![1, 2, 4, 5, 7, 8]);
    }

    #[test]
    fn kinds_round_trip_by_name() {
        for k in [JobKind::NetworkPass, JobKind::TileScore] {
            assert_eq!(JobKind::from_name(k.name()), Some(k));
        }
        assert_eq!(JobKind::from_name("other"), None);
    }

    #[test]
    fn block_on_returns_a_ready_value() {
        assert_eq!(block_on(async { 6 * 7 }), 42);
    }
}
