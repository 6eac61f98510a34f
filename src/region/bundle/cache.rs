//! A least-recently-used cache of decoded tiles, bounded by bytes.
//!
//! The rerank reads the local features of the few tiles retrieval ranks
//! first; a photo after it at the same place ranks mostly the same tiles. The
//! cache keeps decoded tiles up to a byte budget and drops the least recently
//! used first, so memory stays bounded however large the bundle. It is shared
//! behind a [`std::sync::Mutex`] (the lock is held for bookkeeping only,
//! never while a block is read or decoded), which works on `wasm32` too.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Mutex, MutexGuard};

/// What a cache holds and has done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// The byte budget.
    pub budget_bytes: u64,
    /// Bytes held now (≤ `budget_bytes`).
    pub bytes: u64,
    /// Entries held now.
    pub entries: usize,
    /// Lookups answered from the cache.
    pub hits: u64,
    /// Lookups that had to load.
    pub misses: u64,
    /// Entries dropped to stay within the budget.
    pub evictions: u64,
}

struct Slot<V> {
    value: V,
    bytes: u64,
    tick: u64,
}

struct State<V> {
    slots: HashMap<usize, Slot<V>>,
    /// Last-use tick → key; the first entry is the least recently used.
    order: BTreeMap<u64, usize>,
    tick: u64,
    stats: CacheStats,
}

/// Values by `usize` key, at most `budget` bytes in all.
pub(crate) struct Lru<V> {
    state: Mutex<State<V>>,
}

impl<V: Clone> Lru<V> {
    /// An empty cache holding at most `budget_bytes` (0: holds nothing).
    pub fn new(budget_bytes: u64) -> Lru<V> {
        Lru {
            state: Mutex::new(State {
                slots: HashMap::new(),
                order: BTreeMap::new(),
                tick: 0,
                stats: CacheStats { budget_bytes, ..CacheStats::default() },
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State<V>> {
        // Nothing panics while the lock is held; a poisoned lock still holds
        // consistent bookkeeping.
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// The value of `key`, marked as just used.
    fn get(&self, key: usize) -> Option<V> {
        let mut s = self.lock();
        s.tick += 1;
        let tick = s.tick;
        let State { slots, order, stats, .. } = &mut *s;
        match slots.get_mut(&key) {
            Some(slot) => {
                order.remove(&slot.tick);
                order.insert(tick, key);
                slot.tick = tick;
                stats.hits += 1;
                Some(slot.value.clone())
            }
            None => {
                stats.misses += 1;
                None
            }
        }
    }

    /// Keeps `value` of `bytes` under `key`, dropping the least recently used
    /// entries until it fits; a value larger than the whole budget is not kept.
    fn insert(&self, key: usize, value: V, bytes: u64) {
        let mut s = self.lock();
        if bytes > s.stats.budget_bytes {
            return;
        }
        s.tick += 1;
        let tick = s.tick;
        let State { slots, order, stats, .. } = &mut *s;
        if let Some(old) = slots.remove(&key) {
            order.remove(&old.tick);
            stats.bytes -= old.bytes;
        }
        while stats.bytes + bytes > stats.budget_bytes {
            let Some((_, victim)) = order.pop_first() else { break };
            if let Some(v) = slots.remove(&victim) {
                stats.bytes -= v.bytes;
                stats.evictions += 1;
            }
        }
        slots.insert(key, Slot { value, bytes, tick });
        order.insert(tick, key);
        stats.bytes += bytes;
        stats.entries = slots.len();
    }

    /// The value of `key`, loaded by `load` (outside the lock) and kept when
    /// absent; `bytes` is what a value costs the budget.
    pub fn get_or_load<E>(
        &self,
        key: usize,
        bytes: impl Fn(&V) -> u64,
        load: impl FnOnce() -> Result<V, E>,
    ) -> Result<V, E> {
        if let Some(v) = self.get(key) {
            return Ok(v);
        }
        let v = load()?;
        self.insert(key, v.clone(), bytes(&v));
        Ok(v)
    }

    /// The counts.
    pub fn stats(&self) -> CacheStats {
        let s = self.lock();
        CacheStats { entries: s.slots.len(), ..s.stats }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(c: &Lru<u64>, key: usize, loads: &mut usize) -> u64 {
        c.get_or_load(
            key,
            |_| 10,
            || {
                *loads += 1;
                Ok::<_, ()>(key as u64 * 7)
            },
        )
        .unwrap()
    }

    #[test]
    fn the_least_recently_used_goes_first_and_the_budget_holds() {
        let c: Lru<u64> = Lru::new(30);
        let mut loads = 0;
        for k in [1, 2, 3] {
            assert_eq!(load(&c, k, &mut loads), k as u64 * 7);
        }
        assert_eq!(load(&c, 1, &mut loads), 7); // 1 is now the most recent
        assert_eq!(loads, 3);
        load(&c, 4, &mut loads); // evicts 2
        let s = c.stats();
        assert_eq!((s.bytes, s.entries, s.evictions, s.hits), (30, 3, 1, 1));
        load(&c, 1, &mut loads);
        load(&c, 3, &mut loads);
        assert_eq!(loads, 4);
        load(&c, 2, &mut loads);
        assert_eq!(loads, 5);
        assert!(c.stats().bytes <= 30);
    }

    #[test]
    fn a_value_above_the_budget_is_returned_but_not_kept() {
        let c: Lru<u64> = Lru::new(5);
        let mut loads = 0;
        load(&c, 1, &mut loads);
        load(&c, 1, &mut loads);
        assert_eq!((loads, c.stats().entries, c.stats().bytes), (2, 0, 0));
        let e = c.get_or_load(9, |_| 1, || Err::<u64, _>("no"));
        assert_eq!(e, Err("no"));
    }
}
