//! Work spread over scoped threads, results in input order: how the native
//! build uses every core without changing a bit of the output.
//!
//! Every item is computed by the same deterministic code whatever thread
//! runs it, and the results come back in the items' order, so the output is
//! the same for any thread count. The WebAssembly build has no threads: it
//! computes one item at a time, and can hand items to helpers ([`Offload`]:
//! the page's other Web Workers).

mod codec;
mod offload;

pub use codec::{ByteReader, ByteWriter};
pub use offload::{block_on, is_offloaded, JobKind, Offload, OffloadFuture};

/// `f` of every item of `items`, `threads` at a time (each on its own scoped
/// thread; at most one thread for one item, or on `wasm32`), in the items'
/// order. A panic in `f` is resumed on the caller's thread.
pub fn map_in_order<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: &(dyn Fn(&T) -> R + Sync),
) -> Vec<R> {
    let threads = if cfg!(target_arch = "wasm32") { 1 } else { threads.max(1) };
    if threads == 1 || items.len() <= 1 {
        return items.iter().map(f).collect();
    }
    let mut out = Vec::with_capacity(items.len());
    for group in items.chunks(threads) {
        std::thread::scope(|s| {
            let handles: Vec<_> = group.iter().map(|it| s.spawn(move || f(it))).collect();
            for h in handles {
                out.push(h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
            }
        });
    }
    out
}

/// The threads to use by default: the machine's cores (1 where unknown).
pub fn available_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_order_for_any_thread_count() {
        let items: Vec<u64> = (0..37).collect();
        let f = |x: &u64| x * x + 1;
        let want: Vec<u64> = items.iter().map(f).collect();
        for threads in [0, 1, 2, 3, 8, 64] {
            assert_eq!(map_in_order(&items, threads, &f), want, "{threads} threads");
        }
        assert!(map_in_order(&[] as &[u64], 4, &f).is_empty());
    }
}
