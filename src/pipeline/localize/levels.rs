//! Scale levels: tiles that share one network GSD, each seen by its own
//! set of query views.

use crate::error::{Error, Result};
use crate::imagery::photo::Photo;
use crate::pipeline::rerank::RankedCandidate;

use super::Localizer;

/// Tiles whose network GSDs (ground metres per network pixel) lie within
/// this fraction of the finest of them share one scale level: one set of
/// query views. A bundle cut at one tile side has one level (edge tiles
/// differ by rounding only); a multi-scale bundle, or one whose regions were
/// cut at different sides, has one level per side.
pub const SCALE_LEVEL_TOLERANCE: f64 = 0.1;

/// Tiles that share one network GSD ([`SCALE_LEVEL_TOLERANCE`]).
#[derive(Clone, Debug)]
pub(super) struct ScaleLevel {
    /// Median network GSD of the level's tiles, metres per network pixel.
    pub(super) gsd_m: f64,
    /// Tile ids, ascending.
    pub(super) tiles: Vec<usize>,
    /// Their global descriptors, row-major in the order of `tiles`; `None`
    /// for the one level of a single-side bundle, whose rows are the
    /// bundle's own ([`Localizer::level_globals`]), not copied.
    pub(super) globals: Option<Vec<f32>>,
}

/// The scale levels of tiles with network GSDs `gsd` (metres per network
/// pixel, indexed by tile id): sorted finest first, a level holding every
/// tile within [`SCALE_LEVEL_TOLERANCE`] of its finest one. Returns the
/// levels' `(median GSD, tile ids)` and each tile's level.
pub(super) fn scale_levels(gsd: &[f64]) -> (Vec<(f64, Vec<usize>)>, Vec<usize>) {
    let mut order: Vec<usize> = (0..gsd.len()).collect();
    order.sort_by(|&a, &b| gsd[a].total_cmp(&gsd[b]).then(a.cmp(&b)));
    let mut levels: Vec<(f64, Vec<usize>)> = Vec::new();
    let mut tile_level = vec![0; gsd.len()];
    let mut finest = f64::NAN;
    for id in order {
        if levels.is_empty() || gsd[id] > finest * (1.0 + SCALE_LEVEL_TOLERANCE) {
            finest = gsd[id];
            levels.push((0.0, Vec::new()));
        }
        let l = levels.len() - 1;
        levels[l].1.push(id);
        tile_level[id] = l;
    }
    for (g, tiles) in levels.iter_mut() {
        let mut v: Vec<f64> = tiles.iter().map(|&t| gsd[t]).collect();
        v.sort_by(f64::total_cmp);
        *g = v[v.len() / 2];
        tiles.sort_unstable();
    }
    (levels, tile_level)
}

impl Localizer {
    /// The scale level whose tile side is nearest (by ratio) the photo's
    /// footprint √(width · height) on the ground, from the scale prior
    /// `photo_gsd_m` (metres per photo pixel); `None` without one.
    pub(super) fn footprint_level(&self, photo: &Photo, photo_gsd_m: Option<f64>) -> Option<usize> {
        let g = photo_gsd_m?;
        let (w, h) = photo.image.dimensions();
        let footprint_m = g * (f64::from(w) * f64::from(h)).sqrt();
        let input_px = f64::from(self.extractor.input_size().0);
        let misfit = |l: &ScaleLevel| (l.gsd_m * input_px / footprint_m).ln().abs();
        let mut best: Option<(usize, f64)> = None;
        for (i, l) in self.levels.iter().enumerate() {
            let m = misfit(l);
            if best.is_none_or(|(_, b)| m < b) {
                best = Some((i, m));
            }
        }
        best.map(|(i, _)| i)
    }

    /// The global descriptors of `level`'s tiles, row-major in its order.
    pub(super) fn level_globals<'a>(&'a self, level: &'a ScaleLevel) -> &'a [f32] {
        level.globals.as_deref().unwrap_or_else(|| self.bundle.globals())
    }

    /// The scale level of tile `id`.
    pub(super) fn level_of(&self, id: usize) -> Result<usize> {
        self.tile_level
            .get(id)
            .copied()
            .ok_or_else(|| Error::internal("scale level", "tile id out of range"))
    }

    /// `(view scale, level GSD in metres)` of the coarsest scale level among
    /// the `candidates` with inliers (all of them when none has any): the
    /// pose's pixel thresholds must admit the coarsest keypoints it pools.
    /// `set_scales[set_of(level)]` is a level's view scale (network pixels
    /// per photo pixel).
    pub(super) fn coarsest_level(
        &self,
        candidates: &[RankedCandidate],
        set_scales: &[f64],
        set_of: impl Fn(usize) -> usize,
    ) -> Result<(f64, f64)> {
        let supported: Vec<&RankedCandidate> =
            candidates.iter().filter(|c| !c.inliers.is_empty()).collect();
        let pool: Vec<&RankedCandidate> =
            if supported.is_empty() { candidates.iter().collect() } else { supported };
        let mut best: Option<(f64, f64)> = None;
        for c in pool {
            let l = self.level_of(c.tile)?;
            let gsd = self.levels.get(l).map(|x| x.gsd_m);
            let scale = set_scales.get(set_of(l)).copied();
            if let (Some(g), Some(s)) = (gsd, scale) {
                if best.is_none_or(|(_, bg)| g > bg) {
                    best = Some((s, g));
                }
            }
        }
        match best {
            Some(b) => Ok(b),
            None => {
                let l = self.levels.last().ok_or_else(|| Error::internal("scale level", "none"))?;
                let s =
                    set_scales.last().ok_or_else(|| Error::internal("scale level", "no view"))?;
                Ok((*s, l.gsd_m))
            }
        }
    }
}
