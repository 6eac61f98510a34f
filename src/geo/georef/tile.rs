//! North-up affine georeferences ([`GeoTransform`]) and georeferenced tiles
//! ([`TileGeoref`]): pixel ↔ CRS ↔ WGS84 ↔ local metres.

use super::crs::{no_anchor, Crs};
use crate::error::{Error, Result, ResultExt};
use crate::geo::projection::{self, LatLon, LocalFrame};

/// Relative tolerance on pixel sizes, and (in pixels) on origins, under which two
/// georeferences of the same image are considered the same (e.g. a GeoTIFF and
/// its PNG copy with a JSON sidecar). Dimensionless; chosen far below any
/// meaningful misregistration and far above decimal round-off in text formats.
pub const SAME_GEOREF_TOLERANCE: f64 = 1e-6;

/// Largest |rotation term| of a world file or GeoTIFF ModelTransformation,
/// relative to the pixel size, still treated as zero (north-up). Dimensionless.
pub const NORTH_UP_ROTATION_TOLERANCE: f64 = 1e-12;

/// A north-up affine georeference: pixel `(x, y)` (crate convention, (0, 0) =
/// centre of the top-left pixel) ↦ CRS
/// `(origin_x + (x + 0.5)·pixel_width, origin_y − (y + 0.5)·pixel_height)`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeoTransform {
    /// CRS of `origin_*` and the pixel sizes.
    pub crs: Crs,
    /// CRS x of the top-left *corner* of pixel (0, 0).
    pub origin_x: f64,
    /// CRS y of the top-left *corner* of pixel (0, 0).
    pub origin_y: f64,
    /// CRS x units per pixel column, > 0.
    pub pixel_width: f64,
    /// CRS y units per pixel row, > 0 (y decreases downwards: north up).
    pub pixel_height: f64,
}

impl GeoTransform {
    /// A validated transform ([`GeoTransform::validate`]).
    pub fn new(
        crs: Crs,
        origin_x: f64,
        origin_y: f64,
        pixel_width: f64,
        pixel_height: f64,
    ) -> Result<Self> {
        let t = GeoTransform { crs, origin_x, origin_y, pixel_width, pixel_height };
        t.validate()?;
        Ok(t)
    }

    /// `Ok` iff the origin is finite, both pixel sizes are finite and > 0, and
    /// for EPSG:4326 the origin is a valid lon/lat.
    pub fn validate(&self) -> Result<()> {
        if !self.origin_x.is_finite() || !self.origin_y.is_finite() {
            return Err(Error::bad_input(
                "georeference origin",
                format!("({}, {}) is not finite", self.origin_x, self.origin_y),
            ));
        }
        for (name, v) in [("pixel width", self.pixel_width), ("pixel height", self.pixel_height)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::bad_input(
                    format!("georeference {name}"),
                    format!("{v} is not a positive size (north-up rasters only)"),
                ));
            }
        }
        if self.crs == Crs::Wgs84 {
            LatLon::new(self.origin_y, self.origin_x)
                .context("georeference origin (EPSG:4326 lon/lat)")?;
        }
        Ok(())
    }

    /// CRS coordinates of pixel `px` (crate pixel convention).
    pub fn pixel_to_crs(&self, px: [f64; 2]) -> [f64; 2] {
        [
            self.origin_x + (px[0] + 0.5) * self.pixel_width,
            self.origin_y - (px[1] + 0.5) * self.pixel_height,
        ]
    }

    /// Pixel (crate convention) of CRS coordinates `xy`; exact inverse of
    /// [`GeoTransform::pixel_to_crs`].
    pub fn crs_to_pixel(&self, xy: [f64; 2]) -> [f64; 2] {
        [
            (xy[0] - self.origin_x) / self.pixel_width - 0.5,
            (self.origin_y - xy[1]) / self.pixel_height - 0.5,
        ]
    }

    /// WGS84 position of pixel `px`; `Unsupported` for [`Crs::LocalMetric`].
    pub fn pixel_to_latlon(&self, px: [f64; 2]) -> Result<LatLon> {
        self.crs.to_latlon(self.pixel_to_crs(px))
    }

    /// Pixel of WGS84 position `p` (UTM CRSs project `p` into their own zone,
    /// even from a neighbouring one); `Unsupported` for [`Crs::LocalMetric`].
    pub fn latlon_to_pixel(&self, p: LatLon) -> Result<[f64; 2]> {
        Ok(self.crs_to_pixel(self.crs.from_latlon(p)?))
    }

    /// `[east, north]` metres of pixel `px` in `frame`. A UTM CRS in the frame's
    /// zone is a pure offset; anything else goes through lat/lon.
    /// `Unsupported` for [`Crs::LocalMetric`].
    pub fn pixel_to_local(&self, frame: &LocalFrame, px: [f64; 2]) -> Result<[f64; 2]> {
        let xy = self.pixel_to_crs(px);
        match self.crs {
            Crs::Utm(zone) => {
                frame.utm_to_local(&projection::Utm { zone, easting_m: xy[0], northing_m: xy[1] })
            }
            _ => frame.latlon_to_local(self.crs.to_latlon(xy)?),
        }
    }

    /// Pixel of local `[east, north]` metres in `frame`; inverse of
    /// [`GeoTransform::pixel_to_local`].
    pub fn local_to_pixel(&self, frame: &LocalFrame, en: [f64; 2]) -> Result<[f64; 2]> {
        let u = frame.local_to_utm(en);
        match self.crs {
            Crs::Utm(zone) if zone == frame.zone() => {
                Ok(self.crs_to_pixel([u.easting_m, u.northing_m]))
            }
            Crs::LocalMetric => Err(no_anchor()),
            _ => self.latlon_to_pixel(projection::from_utm(&u)?),
        }
    }

    /// East and north extent in metres of one pixel centred on `px`. UTM and
    /// local CRSs: the pixel sizes themselves (UTM grid metres); EPSG:4326 and
    /// Web Mercator: measured in the UTM grid of the pixel's own zone.
    pub fn pixel_size_m_at(&self, px: [f64; 2]) -> Result<[f64; 2]> {
        match self.crs {
            Crs::Utm(_) | Crs::LocalMetric => Ok([self.pixel_width, self.pixel_height]),
            Crs::Wgs84 | Crs::WebMercator => {
                let frame = LocalFrame::from_latlon(self.pixel_to_latlon(px)?)?;
                let at = |dx: f64, dy: f64| self.pixel_to_local(&frame, [px[0] + dx, px[1] + dy]);
                let (l, r, t, b) = (at(-0.5, 0.0)?, at(0.5, 0.0)?, at(0.0, -0.5)?, at(0.0, 0.5)?);
                Ok([libm::hypot(r[0] - l[0], r[1] - l[1]), libm::hypot(t[0] - b[0], t[1] - b[1])])
            }
        }
    }

    /// Mean of east and north metres per pixel ([`GeoTransform::pixel_size_m_at`])
    /// at pixel (0, 0). Use [`TileGeoref::ground_sample_distance_m`] for a
    /// tile's centre.
    pub fn ground_sample_distance_m(&self) -> Result<f64> {
        let s = self.pixel_size_m_at([0.0, 0.0])?;
        Ok(0.5 * (s[0] + s[1]))
    }

    /// `true` if `other` has the same CRS and, within [`SAME_GEOREF_TOLERANCE`],
    /// the same pixel sizes (relative) and origin (in pixels).
    pub fn same_as(&self, other: &GeoTransform) -> bool {
        let tol = SAME_GEOREF_TOLERANCE;
        self.crs == other.crs
            && libm::fabs(self.pixel_width - other.pixel_width) <= tol * self.pixel_width
            && libm::fabs(self.pixel_height - other.pixel_height) <= tol * self.pixel_height
            && libm::fabs(self.origin_x - other.origin_x) <= tol * self.pixel_width
            && libm::fabs(self.origin_y - other.origin_y) <= tol * self.pixel_height
    }
}

/// One reference tile: a named image of `width` × `height` pixels and its
/// north-up georeference.
///
/// ```
/// use skyloc::geo::georef::{Crs, GeoTransform, TileGeoref};
///
/// // Half-metre pixels in UTM zone 15N; the origin is the top-left pixel's outer corner.
/// let transform = GeoTransform::new(Crs::from_epsg(32615)?, 576_667.0, 5_188_223.0, 0.5, 0.5)?;
/// let tile = TileGeoref::new("tile.png", 212, 212, transform)?;
/// // Pixel (0, 0) is the centre of the top-left pixel.
/// let xy = tile.transform.pixel_to_crs([0.0, 0.0]);
/// assert_eq!(xy, [576_667.25, 5_188_222.75]);
/// assert_eq!(tile.transform.crs_to_pixel(xy), [0.0, 0.0]);
/// let centre = tile.centre_latlon()?;
/// assert!(tile.contains_latlon(centre));
/// assert_eq!(tile.footprint_m()?, [106.0, 106.0]);
/// # Ok::<(), skyloc::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TileGeoref {
    /// The tile's file name (as in its index, or the file's name).
    pub name: String,
    /// Image width in pixels, > 0.
    pub width: u32,
    /// Image height in pixels, > 0.
    pub height: u32,
    /// Pixel ↔ CRS mapping.
    pub transform: GeoTransform,
}

impl TileGeoref {
    /// A validated tile: sizes > 0, a valid transform, and, for geographic
    /// CRSs, all four outer corners valid positions. `BadInput` names the tile.
    pub fn new(
        name: impl Into<String>,
        width: u32,
        height: u32,
        transform: GeoTransform,
    ) -> Result<Self> {
        let t = TileGeoref { name: name.into(), width, height, transform };
        t.validate()?;
        Ok(t)
    }

    /// See [`TileGeoref::new`].
    pub fn validate(&self) -> Result<()> {
        let ctx = || format!("tile {}", self.name);
        if self.width == 0 || self.height == 0 {
            return Err(Error::bad_input(
                ctx(),
                format!("size {}×{} px is empty", self.width, self.height),
            ));
        }
        self.transform.validate().with_context(ctx)?;
        if self.transform.crs != Crs::LocalMetric {
            for c in self.corners_crs() {
                self.transform.crs.to_latlon(c).with_context(ctx)?;
            }
        }
        Ok(())
    }

    /// Outer corners in CRS coordinates: top-left, top-right, bottom-right,
    /// bottom-left (pixels (−0.5, −0.5), (w − 0.5, −0.5), (w − 0.5, h − 0.5), (−0.5, h − 0.5)).
    pub fn corners_crs(&self) -> [[f64; 2]; 4] {
        let (r, b) = (f64::from(self.width) - 0.5, f64::from(self.height) - 0.5);
        [[-0.5, -0.5], [r, -0.5], [r, b], [-0.5, b]].map(|p| self.transform.pixel_to_crs(p))
    }

    /// Outer corners in WGS84 (order of [`TileGeoref::corners_crs`]).
    pub fn corners_latlon(&self) -> Result<[LatLon; 4]> {
        let c = self.corners_crs();
        Ok([
            self.transform.crs.to_latlon(c[0])?,
            self.transform.crs.to_latlon(c[1])?,
            self.transform.crs.to_latlon(c[2])?,
            self.transform.crs.to_latlon(c[3])?,
        ])
    }

    /// The centre of the image in pixels, ((w − 1)/2, (h − 1)/2).
    pub fn centre_pixel(&self) -> [f64; 2] {
        [0.5 * (f64::from(self.width) - 1.0), 0.5 * (f64::from(self.height) - 1.0)]
    }

    /// WGS84 position of the image centre.
    pub fn centre_latlon(&self) -> Result<LatLon> {
        self.transform.pixel_to_latlon(self.centre_pixel())
    }

    /// `[east–west, north–south]` extent in metres, measured between the
    /// midpoints of opposite outer edges (UTM grid metres in the centre's zone
    /// for geographic CRSs; CRS metres for UTM and local CRSs).
    pub fn footprint_m(&self) -> Result<[f64; 2]> {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let c = self.centre_pixel();
        let t = &self.transform;
        match t.crs {
            Crs::Utm(_) | Crs::LocalMetric => Ok([w * t.pixel_width, h * t.pixel_height]),
            Crs::Wgs84 | Crs::WebMercator => {
                let frame = LocalFrame::from_latlon(self.centre_latlon()?)?;
                let at = |p: [f64; 2]| t.pixel_to_local(&frame, p);
                let (l, r) = (at([-0.5, c[1]])?, at([w - 0.5, c[1]])?);
                let (top, bot) = (at([c[0], -0.5])?, at([c[0], h - 0.5])?);
                Ok([
                    libm::hypot(r[0] - l[0], r[1] - l[1]),
                    libm::hypot(top[0] - bot[0], top[1] - bot[1]),
                ])
            }
        }
    }

    /// Mean metres per pixel at the image centre ([`GeoTransform::pixel_size_m_at`]).
    pub fn ground_sample_distance_m(&self) -> Result<f64> {
        let s = self.transform.pixel_size_m_at(self.centre_pixel())?;
        Ok(0.5 * (s[0] + s[1]))
    }

    /// `true` if pixel `px` lies on the image, edges included:
    /// −0.5 ≤ x ≤ w − 0.5 and −0.5 ≤ y ≤ h − 0.5.
    pub fn contains_pixel(&self, px: [f64; 2]) -> bool {
        (-0.5..=f64::from(self.width) - 0.5).contains(&px[0])
            && (-0.5..=f64::from(self.height) - 0.5).contains(&px[1])
    }

    /// `true` if CRS coordinates `xy` fall on the image ([`TileGeoref::contains_pixel`]).
    pub fn contains_crs(&self, xy: [f64; 2]) -> bool {
        self.contains_pixel(self.transform.crs_to_pixel(xy))
    }

    /// `true` if `p` falls on the image; `false` also when `p` cannot be put
    /// into the tile's CRS (invalid, out of the projection's range, or LOCAL).
    pub fn contains_latlon(&self, p: LatLon) -> bool {
        self.transform.latlon_to_pixel(p).is_ok_and(|px| self.contains_pixel(px))
    }
}

#[cfg(test)]
pub(super) mod fixtures {
    use super::*;
    use crate::geo::projection::UtmZone;

    pub(crate) fn utm15() -> Crs {
        Crs::Utm(UtmZone { number: 15, north: true })
    }

    pub(crate) fn brighton() -> GeoTransform {
        GeoTransform::new(
            utm15(),
            576667.262871,
            5188223.1477,
            0.5003290000000423,
            0.5001358962266372,
        )
        .unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::{brighton, utm15};
    use super::*;
    use crate::error::ErrorKind;
    use crate::geo::georef::tile_from_corners;
    use crate::geo::projection::UtmZone;

    #[test]
    fn pixel_crs_round_trip_and_convention() {
        let t = brighton();
        // centre of pixel (0,0) is half a pixel from the corner origin
        let c = t.pixel_to_crs([0.0, 0.0]);
        assert!((c[0] - (576667.262871 + 0.5 * t.pixel_width)).abs() < 1e-9);
        assert!((c[1] - (5188223.1477 - 0.5 * t.pixel_height)).abs() < 1e-9);
        let corner = t.pixel_to_crs([-0.5, -0.5]);
        assert_eq!(corner, [t.origin_x, t.origin_y]);
        for px in [[0.0, 0.0], [12.25, -3.5], [211.5, 211.5], [-1e3, 5e3]] {
            let back = t.crs_to_pixel(t.pixel_to_crs(px));
            assert!((back[0] - px[0]).abs() < 1e-9 && (back[1] - px[1]).abs() < 1e-9);
            let ll = t.pixel_to_latlon(px).unwrap();
            let back = t.latlon_to_pixel(ll).unwrap();
            assert!((back[0] - px[0]).abs() < 1e-6 && (back[1] - px[1]).abs() < 1e-6);
        }
    }

    #[test]
    fn transform_validation() {
        assert!(GeoTransform::new(utm15(), f64::NAN, 0.0, 1.0, 1.0).is_err());
        assert!(GeoTransform::new(utm15(), 0.0, 0.0, 0.0, 1.0).is_err());
        assert!(GeoTransform::new(utm15(), 0.0, 0.0, 1.0, -1.0).is_err());
        assert!(GeoTransform::new(Crs::Wgs84, 0.0, 95.0, 1e-5, 1e-5).is_err());
        let t = GeoTransform::new(Crs::Wgs84, 179.9, 10.0, 0.01, 0.01).unwrap();
        assert_eq!(TileGeoref::new("x", 100, 10, t).unwrap_err().kind(), ErrorKind::BadInput);
        assert!(TileGeoref::new("x", 0, 10, brighton()).is_err());
        assert!(TileGeoref::new("x", 10, 10, t).is_ok());
    }

    #[test]
    fn local_frame_conversions_all_crs() {
        let tile = TileGeoref::new("b", 212, 212, brighton()).unwrap();
        let frame = LocalFrame::from_latlon(tile.centre_latlon().unwrap()).unwrap();
        let px = [30.25, 170.75];
        let en = tile.transform.pixel_to_local(&frame, px).unwrap();
        let back = tile.transform.local_to_pixel(&frame, en).unwrap();
        assert!((back[0] - px[0]).abs() < 1e-9 && (back[1] - px[1]).abs() < 1e-9);
        // The same ground as EPSG:4326 and Web Mercator tiles: pixel ↔ local round trips.
        let c = tile.corners_latlon().unwrap();
        let g = tile_from_corners("g", 212, 212, c[0], c[2]).unwrap();
        let m_tl = projection::to_web_mercator(c[0]).unwrap();
        let m_br = projection::to_web_mercator(c[2]).unwrap();
        let m = GeoTransform::new(
            Crs::WebMercator,
            m_tl[0],
            m_tl[1],
            (m_br[0] - m_tl[0]) / 212.0,
            (m_tl[1] - m_br[1]) / 212.0,
        )
        .unwrap();
        for t in [g.transform, m] {
            let en = t.pixel_to_local(&frame, px).unwrap();
            let back = t.local_to_pixel(&frame, en).unwrap();
            assert!((back[0] - px[0]).abs() < 1e-6 && (back[1] - px[1]).abs() < 1e-6);
            // ~0.5 m pixels; UTM grid is slightly rotated against lat/lon here
            let gsd = t.pixel_size_m_at(px).unwrap();
            assert!((gsd[0] - 0.5).abs() < 0.01 && (gsd[1] - 0.5).abs() < 0.01, "{gsd:?}");
        }
        // A frame in a neighbouring zone still works.
        let f16 = LocalFrame::new(
            projection::to_utm_in(
                tile.centre_latlon().unwrap(),
                UtmZone { number: 16, north: true },
            )
            .unwrap(),
        );
        let en = tile.transform.pixel_to_local(&f16, px).unwrap();
        let back = tile.transform.local_to_pixel(&f16, en).unwrap();
        assert!((back[0] - px[0]).abs() < 1e-6 && (back[1] - px[1]).abs() < 1e-6);
        let fp = tile.footprint_m().unwrap();
        assert!((fp[0] - 106.07).abs() < 0.01 && (fp[1] - 106.03).abs() < 0.01);
        assert!((tile.ground_sample_distance_m().unwrap() - 0.50023).abs() < 1e-4);
    }

    #[test]
    fn local_metric_has_no_latlon() {
        let t = GeoTransform::new(Crs::LocalMetric, -92.82, 92.84, 0.18, 0.18).unwrap();
        let tile = TileGeoref::new("dop", 1024, 1024, t).unwrap();
        assert_eq!(tile.centre_latlon().unwrap_err().kind(), ErrorKind::Unsupported);
        assert!(!tile.contains_latlon(LatLon { lat_deg: 0.0, lon_deg: 0.0 }));
        assert!(tile.contains_crs([0.0, 0.0]));
        assert!(!tile.contains_crs([100.0, 0.0]));
        let f = LocalFrame::from_latlon(LatLon { lat_deg: 0.0, lon_deg: 0.0 }).unwrap();
        assert_eq!(t.pixel_to_local(&f, [0.0, 0.0]).unwrap_err().kind(), ErrorKind::Unsupported);
        assert_eq!(t.local_to_pixel(&f, [0.0, 0.0]).unwrap_err().kind(), ErrorKind::Unsupported);
        assert!((tile.ground_sample_distance_m().unwrap() - 0.18).abs() < 1e-12);
    }

    #[test]
    fn contains_edges() {
        let tile = TileGeoref::new("b", 212, 212, brighton()).unwrap();
        assert!(tile.contains_pixel([-0.5, -0.5]) && tile.contains_pixel([211.5, 211.5]));
        assert!(!tile.contains_pixel([-0.5001, 3.0]) && !tile.contains_pixel([3.0, 211.51]));
        assert!(!tile.contains_pixel([f64::NAN, 3.0]));
        let c = tile.centre_latlon().unwrap();
        assert!(tile.contains_latlon(c));
        assert!(!tile.contains_latlon(LatLon { lat_deg: 46.0, lon_deg: -91.99 }));
        assert!(!tile.contains_latlon(LatLon { lat_deg: 95.0, lon_deg: 0.0 }));
    }
}
