//! The answer to "where was the drone?" and how far to trust it.

use std::fmt;

use crate::error::Result;
use crate::geo::georef::{Crs, TileGeoref};
use crate::geo::projection::LatLon;
use crate::imagery::camera::Camera;
use crate::pipeline::rerank::RankedCandidate;

use super::frame::{georef_of, lift_to_ground, GroundFrame};

/// How trustworthy a [`PositionEstimate`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateStatus {
    /// PnP passed every trust check: position, height, heading, covariance.
    Localized,
    /// PnP was not trusted; the position is the top-1 tile's centre.
    Fallback,
    /// No reference tile supports the photo; no position.
    NotLocalized,
}

/// The answer to "where was the drone?".
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PositionEstimate {
    /// Trust level, see [`EstimateStatus`].
    pub status: EstimateStatus,
    /// WGS84 latitude of the camera centre (or the fallback tile centre), degrees.
    pub lat_deg: Option<f64>,
    /// WGS84 longitude, degrees.
    pub lon_deg: Option<f64>,
    /// Camera height above the ground plane, metres (localized only).
    pub height_m: Option<f64>,
    /// Azimuth of the image's up direction, degrees clockwise from grid
    /// north of the local frame ([`crate::geometry::pnp::Pose::heading_deg`]).
    pub heading_deg: Option<f64>,
    /// Optical axis angle from nadir, degrees.
    pub tilt_deg: Option<f64>,
    /// PnP inliers (0 unless a pose was refined).
    pub inliers: usize,
    /// Pooled 2-D ↔ ground correspondences given to PnP.
    pub correspondences: usize,
    /// RMS reprojection error of the inliers in photo pixels.
    pub rmse_px: Option<f64>,
    /// East/north covariance of the position, m² (localized only): the
    /// PnP's first-order covariance under independent pixel noise, or its
    /// jackknife over photo regions where that is larger
    /// ([`reported_covariance`](super::reported_covariance)), plus, on each axis, the variance of
    /// [`REFERENCE_PIXEL_STD`](super::REFERENCE_PIXEL_STD) ground pixels of the coarsest pooled tile.
    /// The trust checks use the first-order one (`σ` in
    /// [`PnpParams::max_position_std_m`](crate::geometry::pnp::PnpParams::max_position_std_m)).
    pub covariance_en_m2: Option<[[f64; 2]; 2]>,
    /// Plain-language reason when not localized.
    pub reason: Option<String>,
    /// Where the photo's four corners (top-left, top-right, bottom-right,
    /// bottom-left) meet the ground plane, WGS84 `[lat, lon]` degrees
    /// (localized only; `None` when a corner ray misses the ground).
    pub footprint_latlon: Option<Vec<[f64; 2]>>,
    /// The camera centre (or fallback tile centre) in the top tile's CRS:
    /// UTM easting/northing, local metres, Web Mercator metres, or lon/lat
    /// degrees for EPSG:4326 tiles. The only position of a
    /// [`Crs::LocalMetric`] fix.
    pub position_crs: Option<CrsPosition>,
    /// World → camera rotation (rows = camera x right, y down, z forward, in
    /// east/north/up axes of the ground frame; localized only). For UTM
    /// tiles the axes are grid east/north.
    pub rotation_w2c: Option<[[f64; 3]; 3]>,
    /// Caller tile ids of the candidates that were pooled, best first.
    pub top_tiles: Vec<usize>,
    /// The refined pose behind a localized fix, for checking other evidence
    /// against it ([`PositionEstimate::agreeing_inliers`]).
    #[serde(skip)]
    pub solved: Option<SolvedPose>,
}

/// A refined pose with the frame it was solved in and the reprojection
/// threshold (photo pixels) its inliers met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolvedPose {
    /// The ground frame of `pose`.
    pub frame: GroundFrame,
    /// World (frame metres) → camera.
    pub pose: crate::geometry::pnp::Pose,
    /// PnP inlier threshold, photo pixels.
    pub threshold_px: f64,
}

impl PositionEstimate {
    /// How many of candidate `c`'s RANSAC inlier pairs the fix's pose
    /// reprojects within its PnP threshold (`tiles[c.tile]` is the
    /// candidate's georeference, `camera` the photo's): `Some(0)` for a fix
    /// without a pose, `None` when the candidate's tile cannot be expressed
    /// in the pose's frame (another region: it cannot agree).
    pub fn agreeing_inliers(
        &self,
        c: &RankedCandidate,
        tiles: &[TileGeoref],
        camera: &Camera,
    ) -> Result<Option<usize>> {
        let Some(s) = &self.solved else { return Ok(Some(0)) };
        let tile = georef_of(tiles, c.tile)?;
        let mut agree = 0;
        for pair in &c.inliers {
            let Ok(world) = lift_to_ground(tile, &s.frame, pair.tile_px) else { return Ok(None) };
            let close = s.pose.project(camera, world).is_some_and(|q| {
                libm::hypot(q[0] - pair.query_px[0], q[1] - pair.query_px[1]) <= s.threshold_px
            });
            agree += usize::from(close);
        }
        Ok(Some(agree))
    }
}

/// A horizontal position in a tile CRS.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CrsPosition {
    /// The CRS, e.g. `EPSG:32615` or `LOCAL`.
    #[serde(serialize_with = "crs_text")]
    pub crs: Crs,
    /// First coordinate: easting / local x (metres), or longitude (degrees).
    pub x: f64,
    /// Second coordinate: northing / local y (metres), or latitude (degrees).
    pub y: f64,
}

fn crs_text<S: serde::Serializer>(crs: &Crs, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_str(crs)
}

impl PositionEstimate {
    pub(super) fn not_localized(reason: impl Into<String>) -> PositionEstimate {
        PositionEstimate {
            status: EstimateStatus::NotLocalized,
            lat_deg: None,
            lon_deg: None,
            height_m: None,
            heading_deg: None,
            tilt_deg: None,
            inliers: 0,
            correspondences: 0,
            rmse_px: None,
            covariance_en_m2: None,
            reason: Some(reason.into()),
            footprint_latlon: None,
            position_crs: None,
            rotation_w2c: None,
            top_tiles: Vec::new(),
            solved: None,
        }
    }
}

impl fmt::Display for PositionEstimate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let status = match self.status {
            EstimateStatus::Localized => "localized",
            EstimateStatus::Fallback => "not localized (approximate: top-1 tile centre)",
            EstimateStatus::NotLocalized => "not localized",
        };
        writeln!(f, "status      {status}")?;
        if let (Some(lat), Some(lon)) = (self.lat_deg, self.lon_deg) {
            writeln!(f, "position    {lat:.7}, {lon:.7}")?;
        } else if let Some(p) = self.position_crs {
            writeln!(f, "position    x {:.2}, y {:.2} ({})", p.x, p.y, p.crs)?;
        }
        if let Some(h) = self.height_m {
            writeln!(f, "height      {h:.1} m above ground")?;
        }
        if let Some(h) = self.heading_deg {
            writeln!(f, "heading     {h:.1}°")?;
        }
        if let Some(c) = self.covariance_en_m2 {
            writeln!(
                f,
                "σ east/north {:.2} m / {:.2} m",
                c[0][0].max(0.0).sqrt(),
                c[1][1].max(0.0).sqrt()
            )?;
        }
        write!(f, "inliers     {} of {}", self.inliers, self.correspondences)?;
        if let Some(r) = self.rmse_px {
            write!(f, " (RMSE {r:.2} px)")?;
        }
        if let Some(reason) = &self.reason {
            write!(f, "\nreason      {reason}")?;
        }
        Ok(())
    }
}

/// One photo pixel and the ground point (on the local ground plane) it sees.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroundCorrespondence {
    /// Photo pixel, crate pixel convention.
    pub image_px: [f64; 2],
    /// The ground point, WGS84.
    pub ground: LatLon,
}
