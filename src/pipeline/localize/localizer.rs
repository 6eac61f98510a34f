//! [`Localizer`]: the network and a bundle, and the order in which view sets
//! are tried for one photo.

use std::sync::Arc;

use crate::error::{Error, Result};
use crate::features::extractor::Extractor;
use crate::features::matching::DescriptorSet;
use crate::geo::georef::TileGeoref;
use crate::imagery::photo::{decode_photo, Limits, Photo};
use crate::parallel::{block_on, Offload};
use crate::pipeline::rerank::LocalFeatures;
use crate::region::bundle::{Bundle, TileFeatures};

use super::levels::{scale_levels, ScaleLevel};
use super::observer::{Clock, Observer, Stage};
use super::options::{LocateOptions, RotationSearch};
use super::photo::{camera_of, rotations, scale_prior_m, yaw_deg, PhotoGeometry};
use super::report::{LocateReport, LocateStatus, StageTimings};
use super::run::{ScoreCache, ViewsRun};

/// The network and a bundle, ready to localize photos.
///
/// Tiles are grouped into scale levels ([`super::SCALE_LEVEL_TOLERANCE`]).
/// With a scale prior the photo is brought to each level's GSD (one set of
/// views per level), and a tile is only compared with the views of its own
/// level: the descriptors are not scale-invariant, so a region cut at the
/// side that suits its flights (Brighton's DJI photos from 40 m up: 40 m
/// tiles) and another cut at 100 m each get a photo at their own scale.
///
/// ```no_run
/// use skyloc::features::extractor::Extractor;
/// use skyloc::imagery::photo::Limits;
/// use skyloc::pipeline::localize::{Localizer, LocateOptions, LocateStatus, Silent};
/// use skyloc::region::bundle::{Bundle, BundleLimits};
///
/// # fn main() -> skyloc::Result<()> {
/// let model = std::fs::read("models/skyloc.onnx").unwrap();
/// let extractor = Extractor::from_onnx_bytes(&model, "skyloc")?;
/// let bundle = Bundle::open_path("region.skyb".as_ref(), &BundleLimits::default())?;
/// let localizer = Localizer::new(extractor, bundle)?;
///
/// let photo = std::fs::read("DJI_0033.JPG").unwrap();
/// let report =
///     localizer.locate(&photo, &Limits::default(), &LocateOptions::default(), &mut Silent)?;
/// match (report.status, report.lat, report.lon) {
///     (LocateStatus::Localized, Some(lat), Some(lon)) => {
///         println!("{lat:.7}, {lon:.7} on {} PnP inliers", report.inliers)
///     }
///     _ => println!("not localized: {}", report.reason.unwrap_or_default()),
/// }
/// # Ok(())
/// # }
/// ```
#[derive(Clone, Debug)]
pub struct Localizer {
    pub(super) extractor: Extractor,
    pub(super) bundle: Bundle,
    pub(super) georefs: Vec<TileGeoref>,
    pub(super) levels: Vec<ScaleLevel>,
    pub(super) tile_level: Vec<usize>,
}

impl Localizer {
    /// Joins a model and a bundle made with it.
    ///
    /// # Errors
    /// [`Error::BadInput`]: a bundle made with another model, or without
    /// tiles.
    pub fn new(extractor: Extractor, bundle: Bundle) -> Result<Localizer> {
        bundle.check_model(&extractor.model().sha256)?;
        if bundle.is_empty() {
            return Err(Error::bad_input("region bundle", "it has no tiles"));
        }
        let m = extractor.model();
        if bundle.model().descriptor_dim != m.descriptor_dim
            || bundle.model().global_dim != m.global_dim
        {
            return Err(Error::bad_input(
                "region bundle",
                "its descriptor dimensions differ from the model's",
            ));
        }
        let georefs = bundle.georefs();
        // Retrieval needs only the bundle's index: the GSDs and global descriptors.
        let gsd: Vec<f64> = bundle.entries().iter().map(|e| e.network_gsd_m).collect();
        let (groups, tile_level) = scale_levels(&gsd);
        // One level holds every tile in id order: it searches the bundle's own rows.
        let single = groups.len() == 1;
        let mut levels: Vec<ScaleLevel> = groups
            .into_iter()
            .map(|(gsd_m, tiles)| ScaleLevel { gsd_m, tiles, globals: (!single).then(Vec::new) })
            .collect();
        // Tile ids ascend within a level, so rows land in the order of `tiles`.
        let g = m.global_dim;
        for (global, &l) in bundle.globals().chunks_exact(g).zip(&tile_level) {
            if let Some(rows) = levels.get_mut(l).and_then(|level| level.globals.as_mut()) {
                rows.extend_from_slice(global);
            }
        }
        Ok(Localizer { extractor, bundle, georefs, levels, tile_level })
    }

    /// The network GSDs of the bundle's scale levels, finest first, metres
    /// per network pixel (see [`Localizer`]).
    pub fn scale_levels_m(&self) -> Vec<f64> {
        self.levels.iter().map(|l| l.gsd_m).collect()
    }

    /// The name of tile `id` (empty for an id the bundle does not have).
    pub(super) fn tile_name(&self, id: usize) -> String {
        self.georefs.get(id).map(|g| g.name.clone()).unwrap_or_default()
    }

    /// The bundle.
    pub fn bundle(&self) -> &Bundle {
        &self.bundle
    }

    /// The feature extractor.
    pub fn extractor(&self) -> &Extractor {
        &self.extractor
    }

    /// Localizes the photo in `bytes` (JPEG or PNG, checked against `limits`).
    ///
    /// # Errors
    /// Undecodable or over-limit photos ([`crate::imagery::photo::decode_photo`]),
    /// a cancel from `observer`, internal failures. A photo that cannot be
    /// placed is `Ok` with [`LocateStatus::NotLocalized`].
    pub fn locate(
        &self,
        bytes: &[u8],
        limits: &Limits,
        opts: &LocateOptions,
        observer: &mut dyn Observer,
    ) -> Result<LocateReport> {
        block_on(self.locate_offloaded(bytes, limits, opts, observer, None))
    }

    /// [`Localizer::locate`], its network passes and tile reranks shared
    /// with the helpers of `offload` ([`crate::parallel::Offload`]): the
    /// same report, sooner.
    ///
    /// # Errors
    /// As [`Localizer::locate`]; a batch the helpers fail is computed here.
    pub async fn locate_offloaded(
        &self,
        bytes: &[u8],
        limits: &Limits,
        opts: &LocateOptions,
        observer: &mut dyn Observer,
        offload: Option<&dyn Offload>,
    ) -> Result<LocateReport> {
        let mut clock = Clock::start(observer);
        clock.report(Stage::Decode, 0, 1)?;
        let photo = decode_photo(bytes, limits)?;
        let decode = clock.lap();
        let mut report = self.locate_photo_with(&photo, opts, &mut clock, offload).await?;
        report.timings_ms.decode = decode;
        report.timings_ms.total = clock.obs.now_ms() - clock.start;
        Ok(report)
    }

    /// [`Localizer::locate`] for an already decoded photo (timings from
    /// `observer`; decode 0).
    ///
    /// # Errors
    /// As [`Localizer::locate`], less the decoding.
    pub fn locate_photo(
        &self,
        photo: &Photo,
        opts: &LocateOptions,
        observer: &mut dyn Observer,
    ) -> Result<LocateReport> {
        let mut clock = Clock::start(observer);
        let mut report = block_on(self.locate_photo_with(photo, opts, &mut clock, None))?;
        report.timings_ms.total = clock.obs.now_ms() - clock.start;
        Ok(report)
    }

    /// The cheapest views first, more only when they give no trusted fix:
    /// with a yaw prior and [`super::ViewOptions::yaw_first`], the recorded
    /// yaw's view before both; with
    /// [`super::ViewOptions::footprint_level_first`], the scale level that
    /// fits the photo's footprint before every level.
    async fn locate_photo_with(
        &self,
        photo: &Photo,
        opts: &LocateOptions,
        clock: &mut Clock<'_>,
        offload: Option<&dyn Offload>,
    ) -> Result<LocateReport> {
        let all = rotations(photo, opts.view.rotations);
        let (camera, intrinsics, lens, notes) = camera_of(photo, &opts.view)?;
        let photo_gsd_m = if opts.prior.scale_prior { scale_prior_m(photo, &camera) } else { None };
        let geometry = PhotoGeometry { camera, intrinsics, lens, photo_gsd_m };
        let mut views = Vec::new();
        let scores = ScoreCache::default();
        let mut spent = StageTimings::default();
        let mut report = None;
        for (levels, n) in self.tries(photo, opts, all.len(), photo_gsd_m) {
            let run = ViewsRun::new(self, photo, opts, &geometry, (&all[..n], &levels), &scores);
            let mut r = run.locate(clock, &mut views, offload).await?;
            let t = &mut r.timings_ms;
            spent.features += t.features;
            spent.global += t.global;
            spent.rerank += t.rerank;
            spent.pnp += t.pnp;
            (t.features, t.global, t.rerank, t.pnp) =
                (spent.features, spent.global, spent.rerank, spent.pnp);
            r.notes.extend(notes.iter().cloned());
            let done = r.status == LocateStatus::Localized;
            report = Some(r);
            if done {
                break;
            }
        }
        report.ok_or_else(|| Error::internal("locate", "no views were tried"))
    }

    /// The view sets to try in order, each `(scale levels, number of
    /// rotations)` of the `rotation_count` of the rotation search: the
    /// recorded yaw alone before both, the footprint's level before every
    /// level (past the first level set, only with every rotation).
    fn tries(
        &self,
        photo: &Photo,
        opts: &LocateOptions,
        rotation_count: usize,
        photo_gsd_m: Option<f64>,
    ) -> Vec<(Vec<usize>, usize)> {
        let prior = opts.view.rotations == RotationSearch::Auto && yaw_deg(photo).is_some();
        let rotation_tries = if opts.view.yaw_first && prior && rotation_count > 1 {
            vec![1, rotation_count]
        } else {
            vec![rotation_count]
        };
        let every: Vec<usize> = (0..self.levels.len()).collect();
        let level_tries = match self.footprint_level(photo, photo_gsd_m) {
            Some(best) if opts.view.footprint_level_first && self.levels.len() > 1 => {
                vec![vec![best], every]
            }
            _ => vec![every],
        };
        let mut tries = Vec::new();
        for (li, levels) in level_tries.iter().enumerate() {
            for &n in &rotation_tries {
                if li == 0 || n == rotation_count {
                    tries.push((levels.clone(), n));
                }
            }
        }
        tries
    }

    /// Tile `id`'s keypoints and descriptors for the rerank: the only place
    /// the rerank reads a tile's local features, from the bundle's cache or
    /// its features block ([`Bundle::features`]). The caller holds the `Arc`
    /// while it reranks the tile and borrows [`LocalFeatures`] from it
    /// ([`Localizer::rerank_view`]).
    pub(super) fn tile_features(&self, id: usize) -> Result<Arc<TileFeatures>> {
        self.bundle.features(id)
    }

    /// `tile`'s features (of tile `id`) as the rerank sees them.
    pub(super) fn rerank_view<'a>(
        &self,
        tile: &'a TileFeatures,
        id: usize,
    ) -> Result<LocalFeatures<'a>> {
        let g = self
            .georefs
            .get(id)
            .ok_or_else(|| Error::internal("rerank", "tile id out of range"))?;
        Ok(LocalFeatures {
            keypoints: &tile.keypoints,
            descriptors: DescriptorSet::new(
                &tile.descriptors,
                self.extractor.model().descriptor_dim,
            )?,
            image_size: (g.width, g.height),
        })
    }
}
