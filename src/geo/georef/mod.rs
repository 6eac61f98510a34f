//! North-up georeferences of reference tiles, their file formats, pixel ↔ world.
//!
//! # Pixel convention
//!
//! Crate-wide (see the crate docs): continuous `(x, y)` = (column, row) with
//! `(0, 0)` the **centre** of the top-left pixel; the image's top-left corner
//! is `(-0.5, -0.5)` and its bottom-right corner `(w - 0.5, h - 0.5)`.
//! A [`GeoTransform`]'s origin is the CRS position of that top-left *corner*,
//! so pixel `(x, y)` lies at
//! `X = origin_x + (x + 0.5)·pixel_width`, `Y = origin_y − (y + 0.5)·pixel_height`.
//!
//! How each file format's own convention maps onto ours:
//!
//! | source | its convention | ours |
//! |---|---|---|
//! | GeoTIFF, `RasterType` PixelIsArea (default) | raster (0, 0) = top-left corner of pixel (0, 0) | x = raster − 0.5 |
//! | GeoTIFF, PixelIsPoint | raster (0, 0) = centre of pixel (0, 0) | x = raster (origin shifted by half a pixel, as GDAL does) |
//! | world file (`.pgw/.jgw/.tfw/.wld`) | lines 5–6 = centre of the top-left pixel | origin = that − half a pixel |
//! | skyloc sidecar JSON | `origin_x/y` = top-left corner of the top-left pixel | same as [`GeoTransform`] |
//! | Brighton `orthophoto_georef.json` | `top_left_corner_of_top_left_pixel_*` | same |
//! | Brighton `ground_truth.csv` `ortho_px_x/y` | (0, 0) = top-left corner | x = ortho_px_x − 0.5 |
//! | wildnav `map.csv`, aero-vloc `map_metadata.txt` | outer corner lat/lon; `lat = tl + row/h·(br − tl)` with row 0 at the top edge | x = their col − 0.5; the transform is that same linear interpolation in degrees |
//! | OrthoLoC DOP GeoTIFF | PixelIsArea, `X = X0 + col·s` with col 0 at the left edge | x = col − 0.5 |
//!
//! # skyloc sidecar JSON
//!
//! Next to `tile.png`, a `tile.json` (or `tile_georef.json`, `tile.png.json`):
//!
//! ```json
//! {"crs": "EPSG:32615", "origin_x": 576667.262871, "origin_y": 5188223.1477,
//!  "pixel_width": 0.500329, "pixel_height": 0.500136, "width": 212, "height": 212}
//! ```
//!
//! `crs` is `EPSG:326xx`/`EPSG:327xx` (UTM), `EPSG:4326` (x = lon, y = lat, degrees),
//! `EPSG:3857` (Web Mercator metres) or `LOCAL` (a local metric frame, no geographic
//! anchor); `origin_*` is the top-left corner of the top-left pixel in CRS units;
//! both pixel sizes are positive (north up); `width`/`height` are optional and,
//! when present, must equal the image's size.

use crate::error::{excerpt, json_reason, Error, Result, ResultExt};
use crate::geo::projection::{self, LatLon, LocalFrame, UtmZone};

/// Relative tolerance on pixel sizes, and (in pixels) on origins, under which two
/// georeferences of the same image are considered the same (e.g. a GeoTIFF and
/// its PNG copy with a JSON sidecar). Dimensionless; chosen far below any
/// meaningful misregistration and far above decimal round-off in text formats.
pub const SAME_GEOREF_TOLERANCE: f64 = 1e-6;

/// Largest |rotation term| of a world file or GeoTIFF ModelTransformation,
/// relative to the pixel size, still treated as zero (north-up). Dimensionless.
pub const NORTH_UP_ROTATION_TOLERANCE: f64 = 1e-12;

/// Which file names in a folder are read as a tile index by
/// [`load_region_folder`], in order of preference (the first present wins).
pub const INDEX_FILE_NAMES: [&str; 3] = ["map_available.csv", "map.csv", "map_metadata.txt"];

/// The coordinate reference system of a [`GeoTransform`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Crs {
    /// WGS 84 / UTM (EPSG:326xx, 327xx): x = easting, y = northing, metres.
    Utm(UtmZone),
    /// WGS 84 geographic (EPSG:4326): x = longitude, y = latitude, degrees.
    Wgs84,
    /// WGS 84 / Pseudo-Mercator (EPSG:3857): x, y in Web Mercator metres.
    WebMercator,
    /// A local metric frame (x east, y north, metres) with no known geographic
    /// anchor, as in the anonymised OrthoLoC data. Has no lat/lon.
    LocalMetric,
}

impl Crs {
    /// The EPSG code, or `None` for [`Crs::LocalMetric`].
    pub fn epsg(&self) -> Option<u32> {
        match self {
            Crs::Utm(z) => Some(z.epsg()),
            Crs::Wgs84 => Some(4326),
            Crs::WebMercator => Some(3857),
            Crs::LocalMetric => None,
        }
    }

    /// The CRS of an EPSG code: 326xx/327xx, 4326, 3857 (or its deprecated
    /// alias 3785); `Unsupported` otherwise.
    pub fn from_epsg(code: u32) -> Result<Self> {
        match code {
            4326 => Ok(Crs::Wgs84),
            3857 | 3785 => Ok(Crs::WebMercator),
            _ => UtmZone::from_epsg(code).map(Crs::Utm).map_err(|_| {
                Error::unsupported(
                    format!("EPSG:{code}"),
                    "supported CRSs are EPSG:4326, EPSG:3857 and WGS 84 / UTM (EPSG:326xx/327xx)",
                )
            }),
        }
    }

    /// Parses `EPSG:<code>` (case-insensitive, optionally followed by a space
    /// and any description, e.g. `"EPSG:32615 (WGS 84 / UTM zone 15N)"`) or
    /// `LOCAL`. `BadInput` for other text.
    pub fn parse(text: &str) -> Result<Self> {
        let t = text.trim();
        if t.eq_ignore_ascii_case("local") {
            return Ok(Crs::LocalMetric);
        }
        let rest = t
            .get(..5)
            .filter(|p| p.eq_ignore_ascii_case("epsg:"))
            .and_then(|_| t.get(5..))
            .ok_or_else(|| {
                Error::bad_input("CRS", format!("{} is not EPSG:<code> or LOCAL", excerpt(t)))
            })?;
        let digits: &str = rest.split(|c: char| !c.is_ascii_digit()).next().unwrap_or("");
        let tail = &rest[digits.len()..];
        if digits.is_empty() || !(tail.is_empty() || tail.starts_with(' ')) {
            return Err(Error::bad_input(
                "CRS",
                format!("{} is not EPSG:<code> or LOCAL", excerpt(t)),
            ));
        }
        let code: u32 = digits
            .parse()
            .map_err(|_| Error::bad_input("CRS", format!("{}: bad EPSG code", excerpt(t))))?;
        Crs::from_epsg(code)
    }

    /// `true` if x and y are metres (UTM, Web Mercator, local).
    pub fn is_metric(&self) -> bool {
        !matches!(self, Crs::Wgs84)
    }

    /// The WGS84 position of CRS coordinates `xy`; `Unsupported` for
    /// [`Crs::LocalMetric`], errors of [`projection`](crate::geo::projection) for out-of-range values.
    pub fn to_latlon(&self, xy: [f64; 2]) -> Result<LatLon> {
        match self {
            Crs::Utm(zone) => projection::from_utm(&projection::Utm {
                zone: *zone,
                easting_m: xy[0],
                northing_m: xy[1],
            }),
            Crs::Wgs84 => LatLon::new(xy[1], xy[0]),
            Crs::WebMercator => projection::from_web_mercator(xy),
            Crs::LocalMetric => Err(no_anchor()),
        }
    }

    /// The CRS coordinates of `p`; `Unsupported` for [`Crs::LocalMetric`].
    pub fn from_latlon(&self, p: LatLon) -> Result<[f64; 2]> {
        match self {
            Crs::Utm(zone) => projection::to_utm_in(p, *zone).map(|u| [u.easting_m, u.northing_m]),
            Crs::Wgs84 => p.validate().map(|_| [p.lon_deg, p.lat_deg]),
            Crs::WebMercator => projection::to_web_mercator(p),
            Crs::LocalMetric => Err(no_anchor()),
        }
    }
}

impl core::fmt::Display for Crs {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.epsg() {
            Some(c) => write!(f, "EPSG:{c}"),
            None => f.write_str("LOCAL"),
        }
    }
}

fn no_anchor() -> Error {
    Error::unsupported(
        "CRS LOCAL",
        "a local metric frame has no geographic anchor, so it has no latitude/longitude or UTM position; \
         use pixel_to_crs for its metres",
    )
}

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

/// A tile from the lat/lon of its top-left and bottom-right *outer* corners
/// (wildnav / aero-vloc): EPSG:4326 with pixel sizes (br − tl)/size, i.e. their
/// linear interpolation `lat = tl_lat + row/h·(br_lat − tl_lat)` with their row
/// = our y + 0.5. `BadInput` unless tl is strictly north-west of br; tiles
/// crossing the antimeridian are `Unsupported`.
pub fn tile_from_corners(
    name: &str,
    width: u32,
    height: u32,
    top_left: LatLon,
    bottom_right: LatLon,
) -> Result<TileGeoref> {
    let ctx = || format!("tile {name}");
    top_left.validate().with_context(ctx)?;
    bottom_right.validate().with_context(ctx)?;
    if width == 0 || height == 0 {
        return Err(Error::bad_input(ctx(), format!("size {width}×{height} px is empty")));
    }
    if top_left.lat_deg <= bottom_right.lat_deg {
        return Err(Error::bad_input(
            ctx(),
            format!(
                "top-left latitude {} is not north of bottom-right latitude {}",
                top_left.lat_deg, bottom_right.lat_deg
            ),
        ));
    }
    if top_left.lon_deg >= bottom_right.lon_deg {
        return Err(Error::unsupported(
            ctx(),
            format!(
                "top-left longitude {} is not west of bottom-right longitude {} (south-up, mirrored and \
                 antimeridian-crossing tiles are not supported)",
                top_left.lon_deg, bottom_right.lon_deg
            ),
        ));
    }
    let t = GeoTransform::new(
        Crs::Wgs84,
        top_left.lon_deg,
        top_left.lat_deg,
        (bottom_right.lon_deg - top_left.lon_deg) / f64::from(width),
        (top_left.lat_deg - bottom_right.lat_deg) / f64::from(height),
    )
    .with_context(ctx)?;
    TileGeoref::new(name, width, height, t)
}

/// How a GeoTIFF's raster space relates to its model space (GeoKey 1025).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum RasterType {
    /// Raster (0, 0) is the top-left corner of pixel (0, 0) (the default).
    PixelIsArea,
    /// Raster (0, 0) is the centre of pixel (0, 0).
    PixelIsPoint,
}

/// What [`parse_geotiff`] reads: the image size, its georeference (already
/// converted to the corner-origin [`GeoTransform`]) and the raster type it came in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeoTiffGeoref {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Pixel ↔ CRS mapping in the crate convention.
    pub transform: GeoTransform,
    /// The file's raster type.
    pub raster_type: RasterType,
    /// The value that marks pixels without data (GDAL's `GDAL_NODATA` tag,
    /// 42113), if the file declares one; see [`geotiff_nodata`].
    pub nodata: Option<NoDataValue>,
}

impl GeoTiffGeoref {
    /// The tile named `name`, validated.
    pub fn into_tile(self, name: impl Into<String>) -> Result<TileGeoref> {
        TileGeoref::new(name, self.width, self.height, self.transform)
    }
}

/// TIFF compression codes (tag 259) whose coding is lossy: old-style and
/// new-style JPEG, JPEG 2000, WebP, JPEG XL and DNG lossy JPEG.
pub const LOSSY_TIFF_COMPRESSIONS: [u16; 6] = [6, 7, 34712, 50001, 50002, 34892];

/// A TIFF's declared no-data value (GDAL's `GDAL_NODATA` tag, 42113).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct NoDataValue {
    /// The value every band of a pixel without data holds (may be NaN).
    pub value: f64,
    /// The pixels are lossy-coded ([`LOSSY_TIFF_COMPRESSIONS`]): decoded
    /// values move, so an exact value both misses pixels without data and
    /// hits dark valid ones. GDAL's own advice is an internal mask for lossy
    /// TIFFs; rio-cogeo warns about JPEG with a no-data value. Measured on
    /// the OrthoLoC DOPs (JPEG, GDAL_NODATA 0, no region without data): 46
    /// black shadow pixels, whose masking moved the frame's fix from 1.9 to
    /// 5.0 m; so the reference decoder ignores a lossy file's value.
    pub lossy: bool,
}

/// The no-data value a TIFF declares in GDAL's `GDAL_NODATA` tag (42113):
/// an ASCII number (`"0"`, `"-9999"`, `"nan"`). `None` for a TIFF without the
/// tag; `BadInput` for a tag that is not one number, or bytes that are not a
/// TIFF.
///
/// GDAL keeps one value for all bands; a pixel is taken as no data when
/// every colour band equals it, as GDAL's warper does by default
/// (`UNIFIED_SRC_NODATA`), so a black pixel of an RGB image with nodata 0
/// is no data and a dark red one is not.
pub fn geotiff_nodata(bytes: &[u8]) -> Result<Option<NoDataValue>> {
    let mut dec = tiff::decoder::Decoder::new(std::io::Cursor::new(bytes)).map_err(tiff_err)?;
    read_nodata(&mut dec)
}

fn read_nodata<R: std::io::Read + std::io::Seek>(
    dec: &mut tiff::decoder::Decoder<R>,
) -> Result<Option<NoDataValue>> {
    use tiff::tags::Tag;
    let what = "GeoTIFF GDAL_NODATA tag (42113)";
    let Some(tag) = dec.find_tag(Tag::GdalNodata).map_err(tiff_err)? else {
        return Ok(None);
    };
    let text = tag.into_string().map_err(|_| Error::bad_input(what, "is not ASCII text"))?;
    let trimmed = text.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    let value = trimmed
        .parse::<f64>()
        .map_err(|_| Error::bad_input(what, format!("{} is not a number", excerpt(trimmed))))?;
    let compression = dec.find_tag_unsigned::<u16>(Tag::Compression).map_err(tiff_err)?;
    let lossy = compression.is_some_and(|c| LOSSY_TIFF_COMPRESSIONS.contains(&c));
    Ok(Some(NoDataValue { value, lossy }))
}

/// Bit of the TIFF NewSubfileType tag (254) that marks a transparency mask
/// image (TIFF 6.0 §8), as GDAL writes a dataset's internal no-data mask.
pub const TIFF_SUBFILE_MASK: u32 = 4;

/// How to turn a GDAL no-data mask, which is not read, into an alpha band,
/// which is: the end of the `Unsupported` errors for masked GeoTIFFs.
pub const MASK_TO_ALPHA_HINT: &str = "Write the mask as an alpha band instead \
    (gdal_translate -b 1 -b 2 -b 3 -b mask -colorinterp_4 alpha IN.tif OUT.tif)";

/// At most this many images (IFDs) of a TIFF are looked at for a mask: a
/// GDAL pyramid holds one per overview level and mask, a few dozen at most.
pub const MAX_TIFF_IMAGES_SCANNED: usize = 64;

/// Whether a TIFF holds a transparency mask image (an image whose
/// NewSubfileType has [`TIFF_SUBFILE_MASK`] set), among its first
/// [`MAX_TIFF_IMAGES_SCANNED`] images. Only tags are read; the scan stops,
/// answering `false`, at the first image the decoder cannot parse (the first
/// image's own errors are reported).
pub fn tiff_has_mask_image(bytes: &[u8]) -> Result<bool> {
    use tiff::tags::Tag;
    let mut dec = tiff::decoder::Decoder::new(std::io::Cursor::new(bytes)).map_err(tiff_err)?;
    for _ in 0..MAX_TIFF_IMAGES_SCANNED {
        let kind = dec.find_tag_unsigned::<u32>(Tag::NewSubfileType).unwrap_or(None);
        if kind.is_some_and(|k| k & TIFF_SUBFILE_MASK != 0) {
            return Ok(true);
        }
        if !dec.more_images() || dec.next_image().is_err() {
            break;
        }
    }
    Ok(false)
}

/// The georeference of the first image of a GeoTIFF (tags only; pixels are not
/// decoded). See [`parse_geotiff_with`].
pub fn parse_geotiff(bytes: &[u8]) -> Result<GeoTiffGeoref> {
    parse_geotiff_with(bytes, None)
}

/// Like [`parse_geotiff`], with `crs_override` replacing the CRS the GeoKeys
/// declare (needed for OrthoLoC, whose local metres are tagged EPSG:4326).
///
/// Reads ModelPixelScale (33550) + one ModelTiepoint (33922), or
/// ModelTransformation (34264), and the GeoKeyDirectory (34735):
/// GTModelType 1024, GTRasterType 1025, GeographicType 2048 (4326 only),
/// GeogAngularUnits 2054 (degree), ProjectedCSType 3072 (UTM or 3857),
/// ProjLinearUnits 3076 (metre). Rotated/sheared, south-up, multi-tiepoint
/// (GCP) and user-defined-CRS files are `Unsupported`; malformed files
/// `BadInput`. The result is validated as a tile; EPSG:4326 coordinates that
/// are not valid degrees produce a `BadInput` naming the override.
pub fn parse_geotiff_with(bytes: &[u8], crs_override: Option<Crs>) -> Result<GeoTiffGeoref> {
    parse_geotiff_reader(std::io::Cursor::new(bytes), crs_override)
}

fn tiff_err(e: tiff::TiffError) -> Error {
    match e {
        tiff::TiffError::UnsupportedError(u) => Error::unsupported("GeoTIFF", u.to_string()),
        tiff::TiffError::LimitsExceeded => {
            Error::bad_input("GeoTIFF", "a tag is larger than the decoder's limit")
        }
        other => Error::bad_input("GeoTIFF", other.to_string()),
    }
}

fn parse_geotiff_reader<R: std::io::Read + std::io::Seek>(
    r: R,
    crs_override: Option<Crs>,
) -> Result<GeoTiffGeoref> {
    use tiff::tags::Tag;
    let mut dec = tiff::decoder::Decoder::new(r).map_err(tiff_err)?;
    let (width, height) = dec.dimensions().map_err(tiff_err)?;
    let f64s = |dec: &mut tiff::decoder::Decoder<R>, tag: Tag| -> Result<Option<Vec<f64>>> {
        match dec.find_tag(tag).map_err(tiff_err)? {
            Some(v) => v.into_f64_vec().map(Some).map_err(tiff_err),
            None => Ok(None),
        }
    };
    let scale = f64s(&mut dec, Tag::ModelPixelScaleTag)?;
    let tie = f64s(&mut dec, Tag::ModelTiepointTag)?;
    let matrix = f64s(&mut dec, Tag::ModelTransformationTag)?;
    let keys = match dec.find_tag(Tag::GeoKeyDirectoryTag).map_err(tiff_err)? {
        Some(v) => Some(v.into_u16_vec().map_err(tiff_err)?),
        None => None,
    };
    let keys = match keys {
        Some(k) => parse_geokeys(&k)?,
        None if crs_override.is_some() => GeoKeys::default(),
        None => {
            return Err(Error::bad_input(
                "GeoTIFF",
                "no GeoKeyDirectory tag (34735): not a GeoTIFF",
            ));
        }
    };
    let raster_type = match keys.raster_type {
        None | Some(1) => RasterType::PixelIsArea,
        Some(2) => RasterType::PixelIsPoint,
        Some(v) => {
            return Err(Error::bad_input(
                "GeoTIFF GTRasterTypeGeoKey",
                format!("{v} is not 1 or 2"),
            ))
        }
    };
    let declared = keys.crs();
    let crs = match crs_override {
        Some(c) => c,
        None => declared?,
    };
    let (x00, y00, sx, sy) = raster_origin(scale.as_deref(), tie.as_deref(), matrix.as_deref())?;
    let (origin_x, origin_y) = match raster_type {
        RasterType::PixelIsArea => (x00, y00),
        RasterType::PixelIsPoint => (x00 - 0.5 * sx, y00 + 0.5 * sy),
    };
    let transform = GeoTransform { crs, origin_x, origin_y, pixel_width: sx, pixel_height: sy };
    let nodata = read_nodata(&mut dec)?;
    let g = GeoTiffGeoref { width, height, transform, raster_type, nodata };
    if let Err(e) = TileGeoref::new("", width, height, transform) {
        if crs == Crs::Wgs84 && crs_override.is_none() {
            let c = TileGeoref { name: String::new(), width, height, transform }.corners_crs();
            return Err(Error::bad_input(
                "GeoTIFF",
                format!(
                    "it is tagged EPSG:4326 but spans x {:.6}..{:.6}, y {:.6}..{:.6}, which are not valid \
                     lon/lat degrees; if it is in a local metric frame mislabelled as EPSG:4326 (OrthoLoC \
                     does this), read it with a CRS override of LOCAL ({e})",
                    c[0][0], c[1][0], c[2][1], c[0][1]
                ),
            ));
        }
        return Err(e.context("GeoTIFF"));
    }
    Ok(g)
}

/// Model coordinates of raster (0, 0) and the two pixel sizes.
fn raster_origin(
    scale: Option<&[f64]>,
    tie: Option<&[f64]>,
    matrix: Option<&[f64]>,
) -> Result<(f64, f64, f64, f64)> {
    if let Some(m) = matrix {
        let &[a, b, _, d, e, f, _, h, ..] = m else {
            return Err(Error::bad_input(
                "GeoTIFF ModelTransformationTag",
                format!("{} values, need 16", m.len()),
            ));
        };
        if m.len() != 16 {
            return Err(Error::bad_input(
                "GeoTIFF ModelTransformationTag",
                format!("{} values, need 16", m.len()),
            ));
        }
        if a == 0.0 || f == 0.0 {
            return Err(Error::bad_input(
                "GeoTIFF ModelTransformationTag",
                format!("pixel size ({a}, {f}): a pixel of no width or height is not a raster"),
            ));
        }
        let tol = NORTH_UP_ROTATION_TOLERANCE * libm::fmax(libm::fabs(a), libm::fabs(f));
        if libm::fabs(b) > tol || libm::fabs(e) > tol {
            return Err(Error::unsupported(
                "GeoTIFF ModelTransformationTag",
                "rotated or sheared rasters are not supported (north-up only)",
            ));
        }
        if !(a > 0.0 && f < 0.0) {
            return Err(Error::unsupported(
                "GeoTIFF ModelTransformationTag",
                format!("pixel size ({a}, {f}) is not north-up (need x > 0, y < 0)"),
            ));
        }
        return Ok((d, h, a, -f));
    }
    let (Some(s), Some(t)) = (scale, tie) else {
        return Err(Error::bad_input(
            "GeoTIFF",
            "needs ModelPixelScaleTag (33550) with ModelTiepointTag (33922), or ModelTransformationTag (34264)",
        ));
    };
    let &[sx, sy, ..] = s else {
        return Err(Error::bad_input(
            "GeoTIFF ModelPixelScaleTag",
            format!("{} values, need 3", s.len()),
        ));
    };
    if t.len() != 6 {
        let what = "GeoTIFF ModelTiepointTag";
        return Err(if t.len() > 6 && t.len() % 6 == 0 {
            Error::unsupported(
                what,
                format!("{} tie points (ground-control-point rasters need warping)", t.len() / 6),
            )
        } else {
            Error::bad_input(what, format!("{} values, need 6", t.len()))
        });
    }
    if !(sx > 0.0 && sy > 0.0) {
        return Err(Error::unsupported(
            "GeoTIFF ModelPixelScaleTag",
            format!("scale ({sx}, {sy}) is not positive (south-up or mirrored rasters are not supported)"),
        ));
    }
    let (i, j, x, y) = (t[0], t[1], t[3], t[4]);
    Ok((x - i * sx, y + j * sy, sx, sy))
}

#[derive(Default)]
struct GeoKeys {
    model_type: Option<u16>,
    raster_type: Option<u16>,
    geographic: Option<u16>,
    angular_units: Option<u16>,
    projected: Option<u16>,
    linear_units: Option<u16>,
}

fn parse_geokeys(k: &[u16]) -> Result<GeoKeys> {
    let what = "GeoTIFF GeoKeyDirectoryTag";
    let &[version, _, _, n, ..] = k else {
        return Err(Error::bad_input(
            what,
            format!("{} values, shorter than its 4-value header", k.len()),
        ));
    };
    if version != 1 {
        return Err(Error::unsupported(
            what,
            format!("key directory version {version}, expected 1"),
        ));
    }
    let n = usize::from(n);
    let entries = k.get(4..4 + 4 * n).ok_or_else(|| {
        Error::bad_input(
            what,
            format!("declares {n} keys but holds {}", k.len().saturating_sub(4) / 4),
        )
    })?;
    let mut g = GeoKeys::default();
    for e in entries.chunks_exact(4) {
        let (id, loc, value) = (e[0], e[1], e[3]);
        if loc != 0 {
            continue;
        }
        match id {
            1024 => g.model_type = Some(value),
            1025 => g.raster_type = Some(value),
            2048 => g.geographic = Some(value),
            2054 => g.angular_units = Some(value),
            3072 => g.projected = Some(value),
            3076 => g.linear_units = Some(value),
            _ => {}
        }
    }
    Ok(g)
}

impl GeoKeys {
    fn crs(&self) -> Result<Crs> {
        let what = "GeoTIFF CRS";
        const USER_DEFINED: u16 = 32767;
        let projected = match self.model_type {
            Some(1) => true,
            Some(2) => false,
            Some(3) => return Err(Error::unsupported(what, "geocentric (GTModelType 3) rasters")),
            Some(v) => {
                return Err(Error::bad_input(
                    what,
                    format!("GTModelTypeGeoKey {v} is not 1, 2 or 3"),
                ))
            }
            None => self.projected.is_some(),
        };
        if projected {
            match self.projected {
                None | Some(USER_DEFINED) => Err(Error::unsupported(
                    what,
                    "user-defined or missing ProjectedCSTypeGeoKey (3072): only EPSG-coded CRSs are supported",
                )),
                Some(code) => {
                    if let Some(u) = self.linear_units.filter(|&u| u != 9001) {
                        return Err(Error::unsupported(what, format!("linear unit EPSG:{u}, only metre (9001)")));
                    }
                    Crs::from_epsg(u32::from(code)).context(what)
                }
            }
        } else {
            if let Some(u) = self.angular_units.filter(|&u| u != 9102) {
                return Err(Error::unsupported(
                    what,
                    format!("angular unit EPSG:{u}, only degree (9102)"),
                ));
            }
            match self.geographic {
                Some(4326) => Ok(Crs::Wgs84),
                Some(code) => {
                    Err(Error::unsupported(what, format!("geographic CRS {code}: only EPSG:4326")))
                }
                None => Err(Error::unsupported(what, "no GeographicTypeGeoKey (2048)")),
            }
        }
    }
}

/// A parsed sidecar JSON: the transform and, if the file states it, the image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sidecar {
    /// Pixel ↔ CRS mapping.
    pub transform: GeoTransform,
    /// `(width, height)` in pixels, if given.
    pub size: Option<(u32, u32)>,
}

/// The transform of a sidecar JSON ([`parse_sidecar`]).
pub fn parse_sidecar_json(text: &str) -> Result<GeoTransform> {
    parse_sidecar(text).map(|s| s.transform)
}

/// Parses a sidecar JSON in skyloc's schema (module docs) or Brighton's
/// `orthophoto_georef.json` schema (`crs`, `pixel_size_x_m`, `pixel_size_y_m`,
/// `top_left_corner_of_top_left_pixel_easting/northing`, `width_px`, `height_px`;
/// a metric CRS is required there). `BadInput` names the missing or bad key.
pub fn parse_sidecar(text: &str) -> Result<Sidecar> {
    let what = "sidecar JSON";
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| Error::bad_input(what, json_reason(&e)))?;
    let obj = v.as_object().ok_or_else(|| Error::bad_input(what, "not a JSON object"))?;
    let num = |k: &str| -> Result<f64> {
        obj.get(k)
            .ok_or_else(|| Error::bad_input(what, format!("missing key {k:?}")))?
            .as_f64()
            .ok_or_else(|| Error::bad_input(what, format!("key {k:?} is not a number")))
    };
    let opt_size = |kw: &str, kh: &str| -> Result<Option<(u32, u32)>> {
        let get = |k: &str| -> Result<Option<u32>> {
            match obj.get(k) {
                None | Some(serde_json::Value::Null) => Ok(None),
                Some(x) => x
                    .as_u64()
                    .and_then(|n| u32::try_from(n).ok())
                    .filter(|&n| n > 0)
                    .map(Some)
                    .ok_or_else(|| {
                        Error::bad_input(what, format!("key {k:?} is not a positive integer"))
                    }),
            }
        };
        match (get(kw)?, get(kh)?) {
            (Some(w), Some(h)) => Ok(Some((w, h))),
            (None, None) => Ok(None),
            _ => Err(Error::bad_input(what, format!("{kw:?} and {kh:?} must be given together"))),
        }
    };
    let crs_text = obj
        .get("crs")
        .ok_or_else(|| Error::bad_input(what, "missing key \"crs\""))?
        .as_str()
        .ok_or_else(|| Error::bad_input(what, "key \"crs\" is not a string"))?;
    let crs = Crs::parse(crs_text).context(what)?;
    if obj.contains_key("origin_x") {
        let t = GeoTransform::new(
            crs,
            num("origin_x")?,
            num("origin_y")?,
            num("pixel_width")?,
            num("pixel_height")?,
        )
        .context(what)?;
        Ok(Sidecar { transform: t, size: opt_size("width", "height")? })
    } else if obj.contains_key("top_left_corner_of_top_left_pixel_easting") {
        if !crs.is_metric() {
            return Err(Error::bad_input(what, format!("{crs} with easting/northing keys")));
        }
        let t = GeoTransform::new(
            crs,
            num("top_left_corner_of_top_left_pixel_easting")?,
            num("top_left_corner_of_top_left_pixel_northing")?,
            num("pixel_size_x_m")?,
            num("pixel_size_y_m")?,
        )
        .context(what)?;
        Ok(Sidecar { transform: t, size: opt_size("width_px", "height_px")? })
    } else {
        Err(Error::bad_input(
            what,
            "neither skyloc's schema (origin_x, origin_y, pixel_width, pixel_height) nor \
             top_left_corner_of_top_left_pixel_easting/northing + pixel_size_x_m/y_m",
        ))
    }
}

/// Parses a world file (`.pgw`, `.jgw`, `.tfw`, `.wld`): six numbers, one per
/// line — A (x size), D, B (rotations), E (−y size), C, F (the CRS position of
/// the *centre* of the top-left pixel); the origin becomes (C − A/2, F − E/2).
/// Non-zero rotations and E ≥ 0 are `Unsupported`; anything malformed `BadInput`.
pub fn parse_world_file(text: &str, crs: Crs) -> Result<GeoTransform> {
    let what = "world file";
    let vals: Vec<&str> = text.split_whitespace().collect();
    if vals.len() != 6 {
        return Err(Error::bad_input(what, format!("{} values, need exactly 6", vals.len())));
    }
    let mut v = [0.0f64; 6];
    for (i, (slot, s)) in v.iter_mut().zip(&vals).enumerate() {
        *slot = s.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
            Error::bad_input(what, format!("line {}: {} is not a finite number", i + 1, excerpt(s)))
        })?;
    }
    let [a, d, b, e, c, f] = v;
    if a == 0.0 || e == 0.0 {
        return Err(Error::bad_input(
            what,
            format!("pixel size ({a}, {e}): a pixel of no width or height is not a raster"),
        ));
    }
    let tol = NORTH_UP_ROTATION_TOLERANCE * libm::fmax(libm::fabs(a), libm::fabs(e));
    if libm::fabs(b) > tol || libm::fabs(d) > tol {
        return Err(Error::unsupported(what, "non-zero rotation terms (north-up rasters only)"));
    }
    if !(a > 0.0 && e < 0.0) {
        return Err(Error::unsupported(
            what,
            format!("pixel size ({a}, {e}) is not north-up (need A > 0, E < 0)"),
        ));
    }
    GeoTransform::new(crs, c - 0.5 * a, f - 0.5 * e, a, -e).context(what)
}

/// The CRS of a `.prj` file: `EPSG:<code>` text, or ESRI/OGC WKT whose outermost
/// `AUTHORITY["EPSG","<code>"]` (WKT1) or `ID["EPSG",<code>]` (WKT2) names a
/// supported CRS. Anything else `Unsupported`.
pub fn parse_prj(text: &str) -> Result<Crs> {
    let t = text.trim();
    if let Ok(c) = Crs::parse(t) {
        return Ok(c);
    }
    let upper = t.to_ascii_uppercase();
    for key in ["AUTHORITY[\"EPSG\",\"", "ID[\"EPSG\","] {
        if let Some(i) = upper.rfind(key) {
            let digits: String =
                upper[i + key.len()..].chars().take_while(char::is_ascii_digit).collect();
            if let Ok(code) = digits.parse::<u32>() {
                return Crs::from_epsg(code).context(".prj");
            }
        }
    }
    Err(Error::unsupported(".prj", "no EPSG code found (write EPSG:<code> into the .prj)"))
}

/// Tiles of a tile index plus the names whose images are absent.
#[derive(Clone, Debug, PartialEq)]
pub struct TileIndex {
    /// Tiles whose size is known, in file order.
    pub tiles: Vec<TileGeoref>,
    /// Names listed in the index whose size `size_of` did not know (missing files).
    pub missing: Vec<String>,
}

/// The tiles of a wildnav `map.csv` / `map_available.csv` ([`parse_map_csv_index`]),
/// dropping rows whose image size is unknown.
pub fn parse_map_csv(
    text: &str,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<Vec<TileGeoref>> {
    parse_map_csv_index(text, size_of).map(|i| i.tiles)
}

/// Parses a comma-separated corner index: a header naming the columns
/// `filename, top_left_lat, top_left_lon, bottom_right_lat, bottom_right_lon`
/// (case, spaces, underscores and `long`/`lng` spellings are free; quoted
/// fields allowed) and optionally `width_px, height_px` (or `width, height`).
/// Sizes come from those columns when present, else from `size_of(name)`;
/// rows `size_of` does not know go to [`TileIndex::missing`]. Each tile is built
/// by [`tile_from_corners`]. `BadInput` names the row and column.
pub fn parse_map_csv_index(
    text: &str,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<TileIndex> {
    parse_corner_index(text, "map.csv", split_csv_line, size_of)
}

/// Parses aero-vloc's `map_metadata.txt`: whitespace-separated
/// `filename top_left_lat top_left_lon bottom_right_lat bottom_right_lon`
/// with a header line, otherwise as [`parse_map_csv_index`].
pub fn parse_map_metadata_txt(
    text: &str,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<TileIndex> {
    parse_corner_index(
        text,
        "map_metadata.txt",
        |l| Ok(l.split_whitespace().map(str::to_owned).collect()),
        size_of,
    )
}

fn split_csv_line(line: &str) -> Result<Vec<String>> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut in_quotes = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, in_quotes) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => in_quotes = !in_quotes,
            (',', false) => out.push(core::mem::take(&mut cur).trim().to_owned()),
            _ => cur.push(c),
        }
    }
    if in_quotes {
        return Err(Error::bad_input("CSV", "unterminated quoted field"));
    }
    out.push(cur.trim().to_owned());
    Ok(out)
}

#[derive(Clone, Copy, PartialEq)]
enum Col {
    Name,
    TlLat,
    TlLon,
    BrLat,
    BrLon,
    Width,
    Height,
}

fn column_of(header: &str) -> Option<Col> {
    let h: String = header
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .map(|c| c.to_ascii_lowercase())
        .collect();
    let h = h.strip_suffix("deg").unwrap_or(&h);
    Some(match h {
        "filename" | "file" | "name" | "image" | "tile" => Col::Name,
        "topleftlat" | "tllat" => Col::TlLat,
        "topleftlon" | "topleftlong" | "topleftlng" | "tllon" => Col::TlLon,
        "bottomrightlat" | "brlat" => Col::BrLat,
        "bottomrightlon" | "bottomrightlong" | "bottomrightlng" | "brlon" => Col::BrLon,
        "widthpx" | "width" => Col::Width,
        "heightpx" | "height" => Col::Height,
        _ => return None,
    })
}

fn parse_corner_index(
    text: &str,
    file: &str,
    split: impl Fn(&str) -> Result<Vec<String>>,
    size_of: impl Fn(&str) -> Option<(u32, u32)>,
) -> Result<TileIndex> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty());
    let (hline, header) = lines.next().ok_or_else(|| Error::bad_input(file, "empty file"))?;
    let header = split(header).context(format!("{file} line {hline}"))?;
    let cols: Vec<Option<Col>> = header.iter().map(|h| column_of(h)).collect();
    let idx = |c: Col| cols.iter().position(|&x| x == Some(c));
    let need = [
        (Col::Name, "filename"),
        (Col::TlLat, "top_left_lat"),
        (Col::TlLon, "top_left_lon"),
        (Col::BrLat, "bottom_right_lat"),
        (Col::BrLon, "bottom_right_lon"),
    ];
    let mut at = [0usize; 5];
    for (slot, (c, name)) in at.iter_mut().zip(need) {
        *slot = idx(c).ok_or_else(|| {
            Error::bad_input(
                format!("{file} header"),
                format!("no {name} column in {}", excerpt(&header.join(","))),
            )
        })?;
    }
    let size_cols = match (idx(Col::Width), idx(Col::Height)) {
        (Some(w), Some(h)) => Some((w, h)),
        (None, None) => None,
        _ => {
            return Err(Error::bad_input(
                format!("{file} header"),
                "width and height columns must come together",
            ))
        }
    };
    let mut out = TileIndex { tiles: Vec::new(), missing: Vec::new() };
    for (ln, line) in lines {
        let ctx = || format!("{file} line {ln}");
        let f = split(line).with_context(ctx)?;
        if f.len() != header.len() {
            return Err(Error::bad_input(
                ctx(),
                format!("{} fields, the header has {}", f.len(), header.len()),
            ));
        }
        let name = f[at[0]].as_str();
        if name.is_empty() {
            return Err(Error::bad_input(ctx(), "empty file name"));
        }
        if out.tiles.iter().any(|t| t.name == name) || out.missing.iter().any(|m| m == name) {
            return Err(Error::bad_input(ctx(), format!("tile {} is listed twice", excerpt(name))));
        }
        let num = |i: usize, col: &str| -> Result<f64> {
            f[i].parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::bad_input(ctx(), format!("{col} {} is not a finite number", excerpt(&f[i])))
            })
        };
        let tl = LatLon::new(num(at[1], "top_left_lat")?, num(at[2], "top_left_lon")?)
            .with_context(ctx)?;
        let br = LatLon::new(num(at[3], "bottom_right_lat")?, num(at[4], "bottom_right_lon")?)
            .with_context(ctx)?;
        let size = match size_cols {
            Some((wi, hi)) => {
                let px = |i: usize, col: &str| -> Result<u32> {
                    f[i].parse::<u32>().ok().filter(|&v| v > 0).ok_or_else(|| {
                        Error::bad_input(
                            ctx(),
                            format!("{col} {} is not a positive integer", excerpt(&f[i])),
                        )
                    })
                };
                Some((px(wi, "width")?, px(hi, "height")?))
            }
            None => size_of(name),
        };
        match size {
            Some((w, h)) => {
                out.tiles.push(tile_from_corners(name, w, h, tl, br).with_context(ctx)?)
            }
            None => out.missing.push(name.to_owned()),
        }
    }
    Ok(out)
}

/// Options for [`load_region_folder_with`].
#[cfg(not(target_arch = "wasm32"))]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RegionOptions {
    /// CRS that replaces GeoTIFF GeoKeys and supplies the CRS of world files
    /// without a `.prj` (e.g. `Some(Crs::LocalMetric)` for OrthoLoC).
    pub crs_override: Option<Crs>,
}

/// What [`load_region_folder_with`] found.
#[cfg(not(target_arch = "wasm32"))]
#[derive(Clone, Debug, PartialEq)]
pub struct RegionFolder {
    /// Georeferenced images: in index order when an index file was used,
    /// otherwise sorted by path.
    pub tiles: Vec<(std::path::PathBuf, TileGeoref)>,
    /// Files that were not used, each with the reason (missing from an
    /// index, an image without a georeference, a GeoTIFF duplicated by a PNG).
    pub skipped: Vec<(std::path::PathBuf, String)>,
}

/// The georeferenced images of a folder ([`load_region_folder_with`] with no CRS override).
#[cfg(not(target_arch = "wasm32"))]
pub fn load_region_folder(dir: &std::path::Path) -> Result<Vec<(std::path::PathBuf, TileGeoref)>> {
    load_region_folder_with(dir, &RegionOptions::default()).map(|r| r.tiles)
}

/// Discovers the georeferenced images of `dir` (not recursive).
///
/// * If one of [`INDEX_FILE_NAMES`] exists, the first present is the whole
///   answer: its rows whose images exist (sizes read from the image headers
///   and checked against the index's width/height columns, if any).
/// * Otherwise every `.tif/.tiff` is read as a GeoTIFF, and every
///   `.png/.jpg/.jpeg` with a sidecar `<stem>.json`, `<stem>_georef.json` or
///   `<name>.json`, or else a world file `<stem>.{pgw,pngw,jgw,jpgw,wld}`
///   (CRS from `<stem>.prj` or [`RegionOptions::crs_override`]), is a tile.
///   A GeoTIFF and a PNG/JPEG with the same stem and the same georeference
///   count once, as the PNG/JPEG (the WASM build cannot decode TIFF pixels);
///   if they disagree, `BadInput`. Images without a georeference are skipped.
///   A GeoTIFF with a GDAL external mask (`<name>.msk`) is `Unsupported`: the
///   mask is not read, and its fill would be described as ground.
///
/// Errors name the file; a folder with no georeferenced image is `BadInput`.
#[cfg(not(target_arch = "wasm32"))]
pub fn load_region_folder_with(
    dir: &std::path::Path,
    opts: &RegionOptions,
) -> Result<RegionFolder> {
    use std::path::{Path, PathBuf};
    let shown = |p: &Path| p.display().to_string();
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(shown(dir), &e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let file_name = |p: &Path| p.file_name().and_then(|n| n.to_str()).unwrap_or("").to_owned();
    let ext = |p: &Path| p.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let read_text = |p: &Path| {
        crate::files::read_text_bounded(p, crate::files::MAX_TEXT_FILE_BYTES, "text file")
    };
    let image_size = |p: &Path| -> Result<(u32, u32)> {
        image::ImageReader::open(p)
            .map_err(|e| Error::io(shown(p), &e))?
            .with_guessed_format()
            .map_err(|e| Error::io(shown(p), &e))?
            .into_dimensions()
            .map_err(|e| Error::bad_input(shown(p), format!("cannot read the image size: {e}")))
    };
    let mut out = RegionFolder { tiles: Vec::new(), skipped: Vec::new() };

    if let Some(index) = INDEX_FILE_NAMES.iter().map(|n| dir.join(n)).find(|p| p.is_file()) {
        let ictx = shown(&index);
        let text = read_text(&index)?;
        let listed = |name: &str| -> Option<PathBuf> {
            let rel = Path::new(name);
            let safe = rel.components().all(|c| matches!(c, std::path::Component::Normal(_)));
            let p = dir.join(rel);
            (safe && p.is_file()).then_some(p)
        };
        let size_of = |name: &str| listed(name).and_then(|p| image_size(&p).ok());
        let parsed = if file_name(&index).ends_with(".txt") {
            parse_map_metadata_txt(&text, size_of)
        } else {
            parse_map_csv_index(&text, size_of)
        }
        .context(&ictx)?;
        for m in parsed.missing {
            out.skipped.push((dir.join(&m), format!("listed in {ictx} but absent or unreadable")));
        }
        for t in parsed.tiles {
            let Some(p) = listed(&t.name) else {
                out.skipped.push((dir.join(&t.name), format!("listed in {ictx} but absent")));
                continue;
            };
            let (w, h) = image_size(&p)?;
            if (w, h) != (t.width, t.height) {
                return Err(Error::bad_input(
                    ictx.clone(),
                    format!("{} is {w}×{h} px but the index says {}×{}", t.name, t.width, t.height),
                ));
            }
            out.tiles.push((p, t));
        }
    } else {
        let exists = |p: &Path| files.iter().any(|f| f == p);
        let mut tiffs: Vec<(PathBuf, TileGeoref)> = Vec::new();
        for p in files.iter().filter(|p| matches!(ext(p).as_str(), "tif" | "tiff")) {
            if exists(&dir.join(format!("{}.msk", file_name(p)))) {
                return Err(Error::unsupported(
                    shown(p),
                    format!(
                        "it has an external no-data mask (GDAL's .msk file), which is not read: \
                         its pixels without data would be described as ground. \
                         {MASK_TO_ALPHA_HINT}"
                    ),
                ));
            }
            let f = std::fs::File::open(p).map_err(|e| Error::io(shown(p), &e))?;
            let g = parse_geotiff_reader(std::io::BufReader::new(f), opts.crs_override)
                .context(shown(p))?;
            tiffs.push((p.clone(), g.into_tile(file_name(p)).context(shown(p))?));
        }
        for p in files.iter().filter(|p| matches!(ext(p).as_str(), "png" | "jpg" | "jpeg")) {
            let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            let name = file_name(p);
            let sidecar =
                [format!("{stem}.json"), format!("{stem}_georef.json"), format!("{name}.json")]
                    .into_iter()
                    .map(|n| dir.join(n))
                    .find(|c| exists(c));
            let world = ["pgw", "pngw", "jgw", "jpgw", "wld"]
                .into_iter()
                .map(|e| p.with_extension(e))
                .find(|c| exists(c));
            let (transform, declared) = if let Some(s) = &sidecar {
                let sc = parse_sidecar(&read_text(s)?).context(shown(s))?;
                (sc.transform, sc.size)
            } else if let Some(wf) = &world {
                let prj = p.with_extension("prj");
                let crs = if exists(&prj) {
                    parse_prj(&read_text(&prj)?).context(shown(&prj))?
                } else {
                    opts.crs_override.ok_or_else(|| {
                        Error::bad_input(
                            shown(wf),
                            format!("world file without a CRS: add {} or set a CRS", shown(&prj)),
                        )
                    })?
                };
                (parse_world_file(&read_text(wf)?, crs).context(shown(wf))?, None)
            } else {
                out.skipped.push((p.clone(), "no sidecar JSON or world file".to_owned()));
                continue;
            };
            let (w, h) = image_size(p)?;
            if let Some((dw, dh)) = declared.filter(|&d| d != (w, h)) {
                return Err(Error::bad_input(
                    shown(p),
                    format!("image is {w}×{h} px but its sidecar says {dw}×{dh}"),
                ));
            }
            let tile = TileGeoref::new(name, w, h, transform).context(shown(p))?;
            if let Some(i) = tiffs.iter().position(|(tp, _)| tp.file_stem() == p.file_stem()) {
                let (tp, tt) = &tiffs[i];
                if (tt.width, tt.height) != (w, h) || !tt.transform.same_as(&tile.transform) {
                    return Err(Error::bad_input(
                        shown(p),
                        format!(
                            "its georeference disagrees with the GeoTIFF {} of the same name",
                            shown(tp)
                        ),
                    ));
                }
                out.skipped
                    .push((tp.clone(), format!("same pixels and georeference as {}", shown(p))));
                tiffs.remove(i);
            }
            out.tiles.push((p.clone(), tile));
        }
        out.tiles.extend(tiffs);
        out.tiles.sort_by(|a, b| a.0.cmp(&b.0));
    }
    if out.tiles.is_empty() {
        return Err(Error::bad_input(
            shown(dir),
            "no georeferenced image found (GeoTIFF, PNG/JPEG + sidecar JSON or world file, map.csv, map_metadata.txt)",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    fn utm15() -> Crs {
        Crs::Utm(UtmZone { number: 15, north: true })
    }

    fn brighton() -> GeoTransform {
        GeoTransform::new(
            utm15(),
            576667.262871,
            5188223.1477,
            0.5003290000000423,
            0.5001358962266372,
        )
        .unwrap()
    }

    #[test]
    fn crs_parse_and_epsg() {
        assert_eq!(Crs::parse("EPSG:32615 (WGS 84 / UTM zone 15N)").unwrap(), utm15());
        assert_eq!(Crs::parse(" epsg:4326").unwrap(), Crs::Wgs84);
        assert_eq!(Crs::parse("EPSG:3857").unwrap(), Crs::WebMercator);
        assert_eq!(Crs::parse("local").unwrap(), Crs::LocalMetric);
        assert_eq!(Crs::parse("EPSG:32615x").unwrap_err().kind(), ErrorKind::BadInput);
        assert_eq!(Crs::parse("EPSG:").unwrap_err().kind(), ErrorKind::BadInput);
        assert_eq!(Crs::parse("WGS84").unwrap_err().kind(), ErrorKind::BadInput);
        assert_eq!(Crs::parse("EPSG:99999999999").unwrap_err().kind(), ErrorKind::BadInput);
        assert_eq!(Crs::parse("EPSG:2056").unwrap_err().kind(), ErrorKind::Unsupported);
        assert_eq!(Crs::parse("é").unwrap_err().kind(), ErrorKind::BadInput);
        for c in [utm15(), Crs::Wgs84, Crs::WebMercator] {
            assert_eq!(Crs::from_epsg(c.epsg().unwrap()).unwrap(), c);
            assert_eq!(Crs::parse(&c.to_string()).unwrap(), c);
        }
    }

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

    #[test]
    fn world_file() {
        let t = parse_world_file("0.5\n0\n0\n-0.25\n1000.25\n2000.125\n", utm15()).unwrap();
        assert_eq!(
            (t.origin_x, t.origin_y, t.pixel_width, t.pixel_height),
            (1000.0, 2000.25, 0.5, 0.25)
        );
        assert_eq!(t.pixel_to_crs([0.0, 0.0]), [1000.25, 2000.125]);
        let e = |s: &str| parse_world_file(s, utm15()).unwrap_err().kind();
        assert_eq!(e("0.5 0.1 0 -0.5 0 0"), ErrorKind::Unsupported);
        assert_eq!(e("0.5 0 0 0.5 0 0"), ErrorKind::Unsupported);
        assert_eq!(e("0.5 0 0 -0.5 0"), ErrorKind::BadInput);
        assert_eq!(e("0.5 0 0 -0.5 0 0 7"), ErrorKind::BadInput);
        assert_eq!(e("0.5 0 0 -0.5 nan 0"), ErrorKind::BadInput);
        assert_eq!(e("0.5 0 0 -0.5 x 0"), ErrorKind::BadInput);
        assert_eq!(e(""), ErrorKind::BadInput);
    }

    #[test]
    fn prj() {
        assert_eq!(parse_prj("EPSG:32615").unwrap(), utm15());
        let wkt = r#"PROJCS["WGS 84 / UTM zone 15N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AUTHORITY["EPSG","32615"]]"#;
        assert_eq!(parse_prj(wkt).unwrap(), utm15());
        assert_eq!(
            parse_prj("PROJCRS[\"x\",ID[\"EPSG\",32733]]").unwrap(),
            Crs::Utm(UtmZone { number: 33, north: false })
        );
        assert_eq!(parse_prj("PROJCS[\"no code\"]").unwrap_err().kind(), ErrorKind::Unsupported);
    }

    #[test]
    fn sidecars() {
        let s = parse_sidecar(
            r#"{"crs":"EPSG:32615","origin_x":576667.262871,"origin_y":5188223.1477,
                "pixel_width":0.5003290000000423,"pixel_height":0.5001358962266372,"width":212,"height":212}"#,
        )
        .unwrap();
        assert_eq!(s.transform, brighton());
        assert_eq!(s.size, Some((212, 212)));
        let b = parse_sidecar(
            r#"{"crs":"EPSG:32615 (WGS 84 / UTM zone 15N)","width_px":212,"height_px":212,
                "pixel_size_x_m":0.5003290000000423,"pixel_size_y_m":0.5001358962266372,
                "top_left_corner_of_top_left_pixel_easting":576667.262871,
                "top_left_corner_of_top_left_pixel_northing":5188223.1477}"#,
        )
        .unwrap();
        assert_eq!(b, s);
        let bad = [
            "",
            "[]",
            "{}",
            r#"{"crs":5}"#,
            r#"{"crs":"EPSG:32615"}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":"a","pixel_height":1}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":-1,"pixel_height":1}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":1,"pixel_height":1,"width":3}"#,
            r#"{"crs":"EPSG:32615","origin_x":1,"origin_y":2,"pixel_width":1,"pixel_height":1,"width":0,"height":2}"#,
            r#"{"crs":"EPSG:4326","top_left_corner_of_top_left_pixel_easting":1}"#,
            r#"{"crs":"EPSG:4326","origin_x":1,"origin_y":200,"pixel_width":1,"pixel_height":1}"#,
        ];
        for b in bad {
            let e = parse_sidecar(b).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::BadInput, "{b}: {e}");
        }
        assert_eq!(
            parse_sidecar(r#"{"crs":"EPSG:2056","origin_x":1}"#).unwrap_err().kind(),
            ErrorKind::Unsupported
        );
    }

    const MAP_CSV: &str =
        "Filename, Top_left_lat,Top_left_lon,Bottom_right_lat,Bottom_right_long\n\
        \"sat_map_00.png\",   60.403962,    22.460441,   60.402409,    22.464059\n\
        \"sat_map_07.png\",  60.405514,  22.464053,  60.403961,  22.467671";

    #[test]
    fn map_csv_variants() {
        let idx = parse_map_csv_index(MAP_CSV, |n| (n == "sat_map_00.png").then_some((1469, 1274)))
            .unwrap();
        assert_eq!(idx.missing, vec!["sat_map_07.png".to_owned()]);
        let t = &idx.tiles[0];
        assert_eq!((t.name.as_str(), t.width, t.height), ("sat_map_00.png", 1469, 1274));
        assert_eq!((t.transform.origin_x, t.transform.origin_y), (22.460441, 60.403962));
        // wildnav's own linear interpolation with (col, row) = ours + 0.5
        let p = t.transform.pixel_to_latlon([686.6, 590.4]).unwrap();
        let lat = 60.403962 + 590.9 / 1274.0 * (60.402409 - 60.403962);
        let lon = 22.460441 + 687.1 / 1469.0 * (22.464059 - 22.460441);
        assert!((p.lat_deg - lat).abs() < 1e-12 && (p.lon_deg - lon).abs() < 1e-12);
        let clean = "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon,width_px,height_px\r\n\
            sat_map_00.png,60.403962,22.460441,60.402409,22.464059,1469,1274\r\n";
        let tiles = parse_map_csv(clean, |_| None).unwrap();
        assert_eq!(tiles, vec![t.clone()]);
        // A spreadsheet's UTF-8 byte-order mark before the header.
        let tiles = parse_map_csv(&format!("\u{feff}{clean}"), |_| None).unwrap();
        assert_eq!(tiles, vec![t.clone()]);
    }

    #[test]
    fn index_errors_quote_at_most_the_start_of_a_long_field() {
        let header = "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon";
        let long = "9".repeat(100_000) + "x";
        let e = parse_map_csv(&format!("{header}\na.png,{long},1,0,2\n"), |_| Some((10, 10)));
        let e = e.unwrap_err().to_string();
        assert!(e.contains("top_left_lat") && e.contains("100001 characters"), "{e}");
        assert!(e.len() < 300, "{} characters", e.len());
        let e = parse_map_csv(&format!("{}\n", "h".repeat(100_000)), |_| None).unwrap_err();
        assert!(e.to_string().len() < 300, "{e}");
    }

    #[test]
    fn map_csv_errors() {
        let e = |s: &str| parse_map_csv(s, |_| Some((10, 10))).unwrap_err();
        let h = "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon\n";
        assert_eq!(e("").kind(), ErrorKind::BadInput);
        assert!(e("filename,a,b\nx,1,2").to_string().contains("top_left_lat"));
        let cases = [
            format!("{h}a.png,60.4,22.4,60.3"),
            format!("{h}a.png,north,22.4,60.3,22.5"),
            format!("{h}a.png,95,22.4,60.3,22.5"),
            format!("{h}a.png,60.3,22.4,60.4,22.5"),
            format!("{h}a.png,60.4,22.4,60.3,22.5\na.png,60.4,22.4,60.3,22.5"),
            format!("{h},60.4,22.4,60.3,22.5"),
            format!("{h}\"a.png,60.4,22.4,60.3,22.5"),
            format!("{h}a.png,inf,22.4,60.3,22.5"),
            "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon,width_px\na,1,1,0,2,5".to_owned(),
            "filename,top_left_lat,top_left_lon,bottom_right_lat,bottom_right_lon,width,height\na,1,1,0,2,5,-1".to_owned(),
        ];
        for c in &cases {
            let err = e(c);
            assert_eq!(err.kind(), ErrorKind::BadInput, "{c}: {err}");
        }
        assert!(e(&cases[3]).to_string().contains("line 2"), "{}", e(&cases[3]));
        assert_eq!(e(&format!("{h}a.png,60.4,22.5,60.3,22.4")).kind(), ErrorKind::Unsupported);
        // empty index: fine, no tiles
        assert!(parse_map_csv(h, |_| None).unwrap().is_empty());
    }

    #[test]
    fn map_metadata_txt() {
        let txt = "filename top_left_lat top_left_lon bottom_right_lat bottom_right_lon\n\
            0.png 55.5441183336449 38.24398659277347 55.540385063661006 38.25085304785159\n\
            1.png 55.5441183336449 38.25085304785159 55.540385063661006 38.25771950292972\n";
        let idx = parse_map_metadata_txt(txt, |_| Some((1280, 1230))).unwrap();
        assert_eq!(idx.tiles.len(), 2);
        let c0 = idx.tiles[0].corners_latlon().unwrap();
        let c1 = idx.tiles[1].corners_latlon().unwrap();
        assert!((c0[1].lon_deg - c1[0].lon_deg).abs() < 1e-12);
        assert!(parse_map_metadata_txt("filename x\n0.png 1", |_| None).is_err());
    }

    /// A minimal little-endian TIFF: one 1×1 8-bit strip and the given extra
    /// tags as (tag, type, values as f64 bits or u16s).
    fn tiff_bytes(width: u32, height: u32, extra: &[(u16, Vec<f64>)], keys: &[u16]) -> Vec<u8> {
        let mut entries: Vec<(u16, u16, u32, Vec<u8>)> = vec![
            (256, 4, 1, width.to_le_bytes().to_vec()),
            (257, 4, 1, height.to_le_bytes().to_vec()),
            (258, 3, 1, 8u16.to_le_bytes().to_vec()),
            (259, 3, 1, 1u16.to_le_bytes().to_vec()),
            (262, 3, 1, 1u16.to_le_bytes().to_vec()),
            (273, 4, 1, vec![8, 0, 0, 0]),
            (277, 3, 1, 1u16.to_le_bytes().to_vec()),
            (278, 4, 1, height.to_le_bytes().to_vec()),
            (279, 4, 1, (width * height).to_le_bytes().to_vec()),
        ];
        for (tag, vals) in extra {
            entries.push((
                *tag,
                12,
                vals.len() as u32,
                vals.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ));
        }
        if !keys.is_empty() {
            entries.push((
                34735,
                3,
                keys.len() as u32,
                keys.iter().flat_map(|v| v.to_le_bytes()).collect(),
            ));
        }
        entries.sort_by_key(|e| e.0);
        let pixels = (width * height) as usize;
        let ifd_at = 8 + pixels + (pixels % 2);
        let mut out = b"II*\0".to_vec();
        out.extend((ifd_at as u32).to_le_bytes());
        out.extend(vec![0u8; ifd_at - 8]);
        let data_at = ifd_at + 2 + 12 * entries.len() + 4;
        let mut data: Vec<u8> = Vec::new();
        out.extend((entries.len() as u16).to_le_bytes());
        for (tag, ty, n, bytes) in &entries {
            out.extend(tag.to_le_bytes());
            out.extend(ty.to_le_bytes());
            out.extend(n.to_le_bytes());
            if bytes.len() <= 4 {
                let mut b = bytes.clone();
                b.resize(4, 0);
                out.extend(b);
            } else {
                out.extend(((data_at + data.len()) as u32).to_le_bytes());
                data.extend(bytes);
            }
        }
        out.extend([0u8; 4]);
        out.extend(data);
        out
    }

    const UTM15_KEYS: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32615];

    #[test]
    fn geotiff_scale_tiepoint_and_raster_types() {
        let scale = (33550, vec![0.5, 0.25, 0.0]);
        let tie = (33922, vec![0.0, 0.0, 0.0, 576667.0, 5188223.0, 0.0]);
        let g =
            parse_geotiff(&tiff_bytes(4, 2, &[scale.clone(), tie.clone()], &UTM15_KEYS)).unwrap();
        assert_eq!((g.width, g.height, g.raster_type), (4, 2, RasterType::PixelIsArea));
        assert_eq!(
            g.transform,
            GeoTransform::new(utm15(), 576667.0, 5188223.0, 0.5, 0.25).unwrap()
        );
        // PixelIsPoint: tie point is the centre of pixel (0,0)
        let mut keys = UTM15_KEYS;
        keys[11] = 2;
        let g = parse_geotiff(&tiff_bytes(4, 2, &[scale.clone(), tie.clone()], &keys)).unwrap();
        assert_eq!(g.raster_type, RasterType::PixelIsPoint);
        assert_eq!(g.transform.pixel_to_crs([0.0, 0.0]), [576667.0, 5188223.0]);
        // tie point at raster (2, 1) instead of (0, 0)
        let tie2 = (33922, vec![2.0, 1.0, 0.0, 576668.0, 5188222.75, 0.0]);
        let g = parse_geotiff(&tiff_bytes(4, 2, &[scale.clone(), tie2], &UTM15_KEYS)).unwrap();
        assert_eq!((g.transform.origin_x, g.transform.origin_y), (576667.0, 5188223.0));
        // ModelTransformation
        let m = vec![
            0.5, 0.0, 0.0, 576667.0, 0.0, -0.25, 0.0, 5188223.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            1.0,
        ];
        let g = parse_geotiff(&tiff_bytes(4, 2, &[(34264, m.clone())], &UTM15_KEYS)).unwrap();
        assert_eq!(
            g.transform,
            GeoTransform::new(utm15(), 576667.0, 5188223.0, 0.5, 0.25).unwrap()
        );
        let mut rot = m.clone();
        rot[1] = 0.01;
        let e = parse_geotiff(&tiff_bytes(4, 2, &[(34264, rot)], &UTM15_KEYS)).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported);
    }

    #[test]
    fn geotiff_errors_not_panics() {
        let scale = (33550, vec![0.5, 0.25, 0.0]);
        let tie = (33922, vec![0.0, 0.0, 0.0, 576667.0, 5188223.0, 0.0]);
        let kind = |extra: &[(u16, Vec<f64>)], keys: &[u16]| {
            parse_geotiff(&tiff_bytes(4, 2, extra, keys)).unwrap_err().kind()
        };
        assert_eq!(kind(&[scale.clone(), tie.clone()], &[]), ErrorKind::BadInput);
        assert_eq!(kind(std::slice::from_ref(&scale), &UTM15_KEYS), ErrorKind::BadInput);
        assert_eq!(
            kind(&[(33550, vec![0.5, -0.25, 0.0]), tie.clone()], &UTM15_KEYS),
            ErrorKind::Unsupported
        );
        let two_ties = (33922, [tie.1.clone(), tie.1.clone()].concat());
        assert_eq!(kind(&[scale.clone(), two_ties], &UTM15_KEYS), ErrorKind::Unsupported);
        assert_eq!(kind(&[scale.clone(), (33922, vec![0.0; 5])], &UTM15_KEYS), ErrorKind::BadInput);
        let mut k = UTM15_KEYS;
        k[15] = 32767;
        assert_eq!(kind(&[scale.clone(), tie.clone()], &k), ErrorKind::Unsupported);
        k[15] = 2056;
        assert_eq!(kind(&[scale.clone(), tie.clone()], &k), ErrorKind::Unsupported);
        assert_eq!(kind(&[scale.clone(), tie.clone()], &[1, 1, 0, 9]), ErrorKind::BadInput);
        assert_eq!(kind(&[scale.clone(), tie.clone()], &[1, 1]), ErrorKind::BadInput);
        // EPSG:4326 tagged local metres (OrthoLoC) → BadInput with a hint; override works
        let wgs = [1u16, 1, 0, 2, 1024, 0, 1, 2, 2048, 0, 1, 4326];
        let ortho =
            [(33550, vec![0.18, 0.18, 0.0]), (33922, vec![0.0, 0.0, 0.0, -92.8, 92.8, 0.0])];
        let bytes = tiff_bytes(1024, 1, &ortho, &wgs);
        let e = parse_geotiff(&bytes).unwrap_err();
        assert!(e.kind() == ErrorKind::BadInput && e.to_string().contains("LOCAL"), "{e}");
        let g = parse_geotiff_with(&bytes, Some(Crs::LocalMetric)).unwrap();
        assert_eq!(g.transform.crs, Crs::LocalMetric);
        // garbage and truncations
        let good = tiff_bytes(4, 2, &[scale, tie], &UTM15_KEYS);
        assert!(parse_geotiff(&good).is_ok());
        for n in 0..good.len() {
            let _ = parse_geotiff(&good[..n]);
        }
        for i in 0..good.len() {
            let mut b = good.clone();
            b[i] ^= 0xA5;
            let _ = parse_geotiff(&b);
        }
        assert!(parse_geotiff(b"not a tiff at all").is_err());
    }
}
