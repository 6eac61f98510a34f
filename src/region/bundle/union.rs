//! Several opened bundles read as one ([`Bundle::union`]): the regions a user
//! has active at once, searched together for every photo.

use std::sync::Arc;

use super::cache::CacheStats;
use super::{georef_key, Bundle, GlobalCoding, Store, TileFeatures};
use crate::error::{Error, Result};

/// The parts of a union and the tile id each starts at.
pub(super) struct Parts {
    /// `starts[i]`: the union's tile id of part `i`'s tile 0 (ascending).
    starts: Vec<usize>,
    parts: Vec<Bundle>,
}

impl Parts {
    /// The part holding the union's tile `id`, and the id within it.
    fn part_of(&self, id: usize) -> Result<(&Bundle, usize)> {
        let i = self.starts.partition_point(|&s| s <= id).checked_sub(1);
        let found = i.and_then(|i| Some((self.parts.get(i)?, id - self.starts[i])));
        found.ok_or_else(|| Error::internal("bundle union", "tile id out of range"))
    }

    pub(super) fn features(&self, id: usize) -> Result<Arc<TileFeatures>> {
        let (b, local) = self.part_of(id)?;
        b.features(local)
    }

    pub(super) fn image(&self, id: usize) -> Result<Vec<u8>> {
        let (b, local) = self.part_of(id)?;
        b.image(local)
    }

    pub(super) fn verify(&self) -> Result<()> {
        self.parts.iter().try_for_each(Bundle::verify)
    }

    pub(super) fn cache_stats(&self) -> CacheStats {
        let mut sum = CacheStats::default();
        for s in self.parts.iter().map(Bundle::cache_stats) {
            sum.budget_bytes += s.budget_bytes;
            sum.bytes += s.bytes;
            sum.entries += s.entries;
            sum.hits += s.hits;
            sum.misses += s.misses;
            sum.evictions += s.evictions;
        }
        sum
    }
}

impl Bundle {
    /// The bundles `parts` read as one: their tiles in order (part 0's
    /// first), their regions, the first part's tiling record with every
    /// part's multi-scale regions. Each part keeps its own byte source and
    /// features cache.
    ///
    /// # Errors
    /// [`Error::BadInput`] for no parts, parts made with different models,
    /// or two parts holding the same imagery at the same place (the same
    /// georeference and the same global descriptor): such a twin would
    /// confirm every fix there by itself (see [`super::check_no_repeated_tile`]).
    pub fn union(parts: Vec<Bundle>) -> Result<Bundle> {
        let first = parts.first().ok_or_else(|| Error::bad_input("regions", "none is active"))?;
        if let Some(other) = parts.iter().find(|p| p.model.sha256 != first.model.sha256) {
            return Err(Error::bad_input(
                "regions",
                format!(
                    "{:?} was built with another model than {:?}: rebuild it with this one",
                    other.regions, first.regions
                ),
            ));
        }
        check_no_twins(&parts)?;
        let mut b = Bundle {
            version: parts.iter().map(|p| p.version).max().unwrap_or(first.version),
            model: first.model.clone(),
            regions: Vec::new(),
            tiling: first.tiling.clone(),
            global_coding: if parts.iter().all(|p| p.global_coding == first.global_coding) {
                first.global_coding
            } else {
                GlobalCoding::F32
            },
            entries: Arc::new(Vec::new()),
            globals: Arc::new(Vec::new()),
            store: Store::Loaded { features: Vec::new(), images: Arc::new(Vec::new()) },
        };
        let mut starts = Vec::with_capacity(parts.len());
        let (mut entries, mut globals) = (Vec::new(), Vec::new());
        for p in &parts {
            starts.push(entries.len());
            entries.extend(p.entries.iter().cloned());
            globals.extend_from_slice(&p.globals);
            for r in &p.regions {
                if !b.regions.contains(r) {
                    b.regions.push(r.clone());
                }
            }
            for (r, sides) in &p.tiling.region_sides_m {
                b.tiling.region_sides_m.entry(r.clone()).or_insert_with(|| sides.clone());
            }
        }
        (b.entries, b.globals) = (Arc::new(entries), Arc::new(globals));
        b.store = Store::Union(Arc::new(Parts { starts, parts }));
        Ok(b)
    }
}

/// [`Error::BadInput`] when two parts hold a tile at the same georeference
/// with the same global descriptor (bit for bit).
fn check_no_twins(parts: &[Bundle]) -> Result<()> {
    type Key = (super::GeorefKey, u64);
    // Every tile seen under its georeference and descriptor hash: (part, id).
    let mut seen: std::collections::HashMap<Key, Vec<(usize, usize)>> =
        std::collections::HashMap::new();
    for (pi, p) in parts.iter().enumerate() {
        for (id, e) in p.entries.iter().enumerate() {
            let g = p.global(id).unwrap_or(&[]);
            let key = (georef_key(&e.georef), super::global_hash(g));
            let earlier = seen.entry(key).or_default();
            let twin = earlier.iter().find(|&&(qi, qid)| {
                qi != pi && super::same_bits(parts[qi].global(qid).unwrap_or(&[]), g)
            });
            if let Some(&(qi, qid)) = twin {
                let q: &Bundle = &parts[qi];
                return Err(Error::bad_input(
                    "regions",
                    format!(
                        "{:?} and {:?} hold the same imagery at the same place (tiles {} and {}): \
                         keep one of them active",
                        q.regions, p.regions, q.entries[qid].georef.name, e.georef.name
                    ),
                ));
            }
            earlier.push((pi, id));
        }
    }
    Ok(())
}
