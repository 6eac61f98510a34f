//! WGS84 ↔ UTM, Web Mercator, and the local east/north frame solvers work in.
//!
//! # Implementation
//!
//! UTM is computed with our own transverse Mercator: Krüger's series in the
//! third flattening `n` to 6th order, in the form of Karney (2011),
//! "Transverse Mercator with an accuracy of a few nanometers" (J. Geodesy 85,
//! eqs. 7–11, 19–21, 35–36), with every transcendental function from `libm`
//! so native and `wasm32` builds give bit-identical results.
//!
//! Accuracy: within 7 nm of PROJ in easting/northing and 6e-14° in the
//! inverse (oracle `tests/oracle/test_geo.py`); why this and not the `utm`
//! crate is in `docs/design.md` ("UTM: our own transverse Mercator").
//!
//! # Frames
//!
//! * [`LatLon`]: WGS84 geodetic latitude/longitude in degrees.
//! * [`Utm`]: easting/northing in metres in one [`UtmZone`] (false easting
//!   500 000 m, false northing 10 000 000 m in the southern hemisphere,
//!   scale 0.9996 on the central meridian), i.e. EPSG:326xx / 327xx.
//! * [`LocalFrame`]: east/north metres = UTM minus an origin, in one zone.
//!   Distances in it are planar UTM grid metres, the paper's metric
//!   (spec §7.1); they differ from true ground metres by the UTM scale
//!   factor (0.9996–1.001 inside a zone).

use crate::error::{Error, Result};

/// WGS84 semi-major axis in metres (EPSG:7030).
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS84 flattening (EPSG:7030), dimensionless.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// UTM scale factor on the central meridian, dimensionless (UTM definition).
pub const UTM_K0: f64 = 0.9996;
/// UTM false easting in metres (UTM definition).
pub const UTM_FALSE_EASTING_M: f64 = 500_000.0;
/// UTM false northing in metres, southern hemisphere only (UTM definition).
pub const UTM_FALSE_NORTHING_SOUTH_M: f64 = 10_000_000.0;
/// Largest |latitude| in degrees accepted for UTM. Official UTM spans 80°S–84°N;
/// the projection is just as accurate at 84°S, so both hemispheres stop at 84°.
pub const UTM_MAX_ABS_LAT_DEG: f64 = 84.0;
/// Largest |longitude − central meridian| in degrees accepted by
/// [`to_utm_in`] / produced by [`from_utm`]. The widest standard zones
/// (Svalbard) reach 6°; 10° leaves room for forced neighbouring zones while the
/// 6th-order Krüger series stays accurate to nanometres (Karney 2011 §4).
pub const UTM_MAX_CENTRAL_MERIDIAN_OFFSET_DEG: f64 = 10.0;
/// Largest |easting − false easting| in metres accepted by [`from_utm`]:
/// 10° of longitude at the equator is about 1 113 km.
pub const UTM_MAX_EASTING_OFFSET_M: f64 = 1_200_000.0;
/// Largest |northing| in metres accepted by [`from_utm`] (beyond any valid UTM
/// northing in either hemisphere, including forced hemispheres).
pub const UTM_MAX_ABS_NORTHING_M: f64 = 20_000_000.0;
/// Largest |latitude| in degrees Web Mercator (EPSG:3857) is defined for
/// (the square world map's edge, atan(sinh π)).
pub const WEB_MERCATOR_MAX_ABS_LAT_DEG: f64 = 85.051_128_779_806_59;
/// Newton iterations for the conformal → geodetic latitude inversion (Karney
/// 2011 eq. 19–21 converges to machine precision in 2–3).
const TAU_NEWTON_ITERATIONS: usize = 5;

const DEG: f64 = core::f64::consts::PI / 180.0;

/// A WGS84 position in degrees: `lat_deg` ∈ [−90, 90] (north positive),
/// `lon_deg` ∈ [−180, 180] (east positive). Every function that takes one
/// checks these ranges and finiteness ([`LatLon::validate`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatLon {
    /// Geodetic latitude in degrees, north positive.
    pub lat_deg: f64,
    /// Longitude in degrees, east positive.
    pub lon_deg: f64,
}

impl LatLon {
    /// A validated position; `BadInput` if not finite or out of range.
    pub fn new(lat_deg: f64, lon_deg: f64) -> Result<Self> {
        let p = LatLon { lat_deg, lon_deg };
        p.validate()?;
        Ok(p)
    }

    /// `Ok` iff both values are finite, |lat| ≤ 90 and |lon| ≤ 180.
    pub fn validate(&self) -> Result<()> {
        if !self.lat_deg.is_finite() || !(-90.0..=90.0).contains(&self.lat_deg) {
            return Err(Error::bad_input(
                "latitude",
                format!("{} is not a latitude in [-90, 90] degrees", self.lat_deg),
            ));
        }
        if !self.lon_deg.is_finite() || !(-180.0..=180.0).contains(&self.lon_deg) {
            return Err(Error::bad_input(
                "longitude",
                format!("{} is not a longitude in [-180, 180] degrees", self.lon_deg),
            ));
        }
        Ok(())
    }
}

/// A UTM zone: `number` 1–60 (6° wide, zone 1 starts at 180°W) and hemisphere.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct UtmZone {
    /// Zone number, 1–60.
    pub number: u8,
    /// `true` for the northern hemisphere (no false northing).
    pub north: bool,
}

impl UtmZone {
    /// A validated zone; `BadInput` unless `number` is 1–60.
    pub fn new(number: u8, north: bool) -> Result<Self> {
        let z = UtmZone { number, north };
        z.validate()?;
        Ok(z)
    }

    /// `Ok` iff the zone number is 1–60.
    pub fn validate(&self) -> Result<()> {
        if (1..=60).contains(&self.number) {
            Ok(())
        } else {
            Err(Error::bad_input(
                "UTM zone",
                format!("zone number {} is not in 1..=60", self.number),
            ))
        }
    }

    /// The EPSG code of WGS 84 / UTM in this zone: 32600 + n (north) or 32700 + n (south).
    pub fn epsg(&self) -> u32 {
        (if self.north { 32600 } else { 32700 }) + u32::from(self.number)
    }

    /// The zone of EPSG 32601–32660 / 32701–32760; `Unsupported` for any other code.
    pub fn from_epsg(code: u32) -> Result<Self> {
        let (north, n) = match code {
            32601..=32660 => (true, code - 32600),
            32701..=32760 => (false, code - 32700),
            _ => {
                return Err(Error::unsupported(
                    format!("EPSG:{code}"),
                    "only WGS 84 / UTM (EPSG:32601-32660, 32701-32760) is a UTM zone",
                ))
            }
        };
        Ok(UtmZone { number: n as u8, north })
    }

    /// The zone's central meridian in degrees: −183 + 6·number.
    pub fn central_meridian_deg(&self) -> f64 {
        -183.0 + 6.0 * f64::from(self.number)
    }
}

impl core::fmt::Display for UtmZone {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}{}", self.number, if self.north { 'N' } else { 'S' })
    }
}

/// A UTM coordinate: easting/northing in metres in `zone` (EPSG:326xx/327xx).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Utm {
    /// Zone and hemisphere the coordinates are in.
    pub zone: UtmZone,
    /// Easting in metres, including the 500 000 m false easting.
    pub easting_m: f64,
    /// Northing in metres, including the 10 000 000 m false northing in the south.
    pub northing_m: f64,
}

/// The standard UTM zone of `p`, including the Norway (32V widened to 3–12°E)
/// and Svalbard (31X, 33X, 35X, 37X; 32X, 34X, 36X unused) exceptions. The
/// hemisphere is north for lat ≥ 0. Longitude 180 belongs to zone 60.
/// `Unsupported` for |lat| > [`UTM_MAX_ABS_LAT_DEG`] (polar: UPS, not UTM).
pub fn utm_zone_for(p: LatLon) -> Result<UtmZone> {
    p.validate()?;
    check_utm_lat(p.lat_deg)?;
    let (lat, lon) = (p.lat_deg, p.lon_deg);
    let mut number = (libm::floor((lon + 180.0) / 6.0) as i32 + 1).clamp(1, 60) as u8;
    if (56.0..64.0).contains(&lat) && (3.0..12.0).contains(&lon) {
        number = 32;
    }
    if lat >= 72.0 {
        if (0.0..9.0).contains(&lon) {
            number = 31;
        } else if (9.0..21.0).contains(&lon) {
            number = 33;
        } else if (21.0..33.0).contains(&lon) {
            number = 35;
        } else if (33.0..42.0).contains(&lon) {
            number = 37;
        }
    }
    Ok(UtmZone { number, north: lat >= 0.0 })
}

fn check_utm_lat(lat_deg: f64) -> Result<()> {
    if libm::fabs(lat_deg) > UTM_MAX_ABS_LAT_DEG {
        return Err(Error::unsupported(
            "latitude",
            format!("{lat_deg}° is outside UTM's ±{UTM_MAX_ABS_LAT_DEG}° (polar regions need UPS)"),
        ));
    }
    Ok(())
}

/// `p` in its standard zone ([`utm_zone_for`]).
///
/// ```
/// use skyloc::geo::projection::{from_utm, to_utm, LatLon};
///
/// let p = LatLon::new(46.84269067, -91.99442728)?;
/// let u = to_utm(p)?;
/// assert_eq!(u.zone.epsg(), 32615);
/// assert!((u.easting_m - 576_673.090).abs() < 1e-3);
/// assert!((u.northing_m - 5_188_173.974).abs() < 1e-3);
/// let back = from_utm(&u)?;
/// assert!((back.lat_deg - p.lat_deg).abs() < 1e-12);
/// assert!((back.lon_deg - p.lon_deg).abs() < 1e-12);
/// # Ok::<(), skyloc::Error>(())
/// ```
pub fn to_utm(p: LatLon) -> Result<Utm> {
    to_utm_in(p, utm_zone_for(p)?)
}

/// `p` projected into a given (forced) `zone`, which may be a neighbouring zone
/// or the other hemisphere (northings then go negative or beyond 10 000 km).
/// `Unsupported` if |lat| > [`UTM_MAX_ABS_LAT_DEG`] or the longitude is more
/// than [`UTM_MAX_CENTRAL_MERIDIAN_OFFSET_DEG`] from the zone's central meridian.
pub fn to_utm_in(p: LatLon, zone: UtmZone) -> Result<Utm> {
    p.validate()?;
    zone.validate()?;
    check_utm_lat(p.lat_deg)?;
    let dlon = wrap_lon_deg(p.lon_deg - zone.central_meridian_deg());
    if libm::fabs(dlon) > UTM_MAX_CENTRAL_MERIDIAN_OFFSET_DEG {
        return Err(Error::unsupported(
            format!("UTM zone {zone}"),
            format!(
                "longitude {}° is {:.3}° from the central meridian (limit {}°)",
                p.lon_deg, dlon, UTM_MAX_CENTRAL_MERIDIAN_OFFSET_DEG
            ),
        ));
    }
    let [x, y] = tm_forward(p.lat_deg * DEG, dlon * DEG);
    let northing = if zone.north { y } else { y + UTM_FALSE_NORTHING_SOUTH_M };
    Ok(Utm { zone, easting_m: x + UTM_FALSE_EASTING_M, northing_m: northing })
}

/// The WGS84 position of `u`. `BadInput` for non-finite or absurd coordinates
/// (|E − 500 000| > [`UTM_MAX_EASTING_OFFSET_M`], |N| > [`UTM_MAX_ABS_NORTHING_M`]);
/// `Unsupported` if the result lies beyond [`UTM_MAX_ABS_LAT_DEG`] or more than
/// [`UTM_MAX_CENTRAL_MERIDIAN_OFFSET_DEG`] from the central meridian.
/// The returned longitude is wrapped into [−180, 180].
pub fn from_utm(u: &Utm) -> Result<LatLon> {
    u.zone.validate()?;
    if !u.easting_m.is_finite()
        || !u.northing_m.is_finite()
        || libm::fabs(u.easting_m - UTM_FALSE_EASTING_M) > UTM_MAX_EASTING_OFFSET_M
        || libm::fabs(u.northing_m) > UTM_MAX_ABS_NORTHING_M
    {
        return Err(Error::bad_input(
            format!("UTM {} coordinate", u.zone),
            format!(
                "({}, {}) m is not a plausible UTM easting/northing",
                u.easting_m, u.northing_m
            ),
        ));
    }
    let x = u.easting_m - UTM_FALSE_EASTING_M;
    let y = if u.zone.north { u.northing_m } else { u.northing_m - UTM_FALSE_NORTHING_SOUTH_M };
    let (lat, dlon) = tm_inverse(x, y);
    let (lat_deg, dlon_deg) = (lat / DEG, dlon / DEG);
    check_utm_lat(lat_deg)?;
    if libm::fabs(dlon_deg) > UTM_MAX_CENTRAL_MERIDIAN_OFFSET_DEG {
        return Err(Error::unsupported(
            format!("UTM zone {}", u.zone),
            format!("easting {} m is {dlon_deg:.3}° from the central meridian", u.easting_m),
        ));
    }
    LatLon::new(lat_deg, wrap_lon_deg(u.zone.central_meridian_deg() + dlon_deg))
}

/// Wraps a longitude difference or longitude into [−180, 180).
fn wrap_lon_deg(lon: f64) -> f64 {
    let w = lon - 360.0 * libm::floor((lon + 180.0) / 360.0);
    if w >= 180.0 {
        w - 360.0
    } else {
        w
    }
}

/// Krüger series coefficients for WGS84, derived once from the flattening.
struct TmCoeffs {
    /// eccentricity e
    e: f64,
    /// k0 · A, the scaled rectifying radius (m)
    k0a: f64,
    alpha: [f64; 6],
    beta: [f64; 6],
}

fn tm_coeffs() -> TmCoeffs {
    let f = WGS84_F;
    let n = f / (2.0 - f);
    let (n2, n3) = (n * n, n * n * n);
    let (n4, n5, n6) = (n3 * n, n3 * n2, n3 * n3);
    let a_rect = WGS84_A_M / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0);
    let alpha = [
        n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0 - 127.0 * n5 / 288.0
            + 7891.0 * n6 / 37800.0,
        13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0 + 281.0 * n5 / 630.0
            - 1983433.0 * n6 / 1935360.0,
        61.0 * n3 / 240.0 - 103.0 * n4 / 140.0 + 15061.0 * n5 / 26880.0 + 167603.0 * n6 / 181440.0,
        49561.0 * n4 / 161280.0 - 179.0 * n5 / 168.0 + 6601661.0 * n6 / 7257600.0,
        34729.0 * n5 / 80640.0 - 3418889.0 * n6 / 1995840.0,
        212378941.0 * n6 / 319334400.0,
    ];
    let beta = [
        n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0 - n4 / 360.0 - 81.0 * n5 / 512.0
            + 96199.0 * n6 / 604800.0,
        n2 / 48.0 + n3 / 15.0 - 437.0 * n4 / 1440.0 + 46.0 * n5 / 105.0
            - 1118711.0 * n6 / 3870720.0,
        17.0 * n3 / 480.0 - 37.0 * n4 / 840.0 - 209.0 * n5 / 4480.0 + 5569.0 * n6 / 90720.0,
        4397.0 * n4 / 161280.0 - 11.0 * n5 / 504.0 - 830251.0 * n6 / 7257600.0,
        4583.0 * n5 / 161280.0 - 108847.0 * n6 / 3991680.0,
        20648693.0 * n6 / 638668800.0,
    ];
    let e = libm::sqrt(f * (2.0 - f));
    TmCoeffs { e, k0a: UTM_K0 * a_rect, alpha, beta }
}

/// τ' (tangent of the conformal latitude) from τ = tan φ (Karney 2011 eq. 7–9).
fn tau_prime(tau: f64, e: f64) -> f64 {
    let tau1 = libm::hypot(1.0, tau);
    let sig = libm::sinh(e * libm::atanh(e * tau / tau1));
    tau * libm::hypot(1.0, sig) - sig * tau1
}

/// Transverse Mercator (k0 = [`UTM_K0`]) of latitude `phi` and longitude offset
/// `lam` from the central meridian, both in radians; returns (x, y) in metres
/// without false easting/northing. |phi| < π/2 (checked by callers).
fn tm_forward(phi: f64, lam: f64) -> [f64; 2] {
    let c = tm_coeffs();
    let tau = libm::tan(phi);
    let taup = tau_prime(tau, c.e);
    let (sl, cl) = (libm::sin(lam), libm::cos(lam));
    let xip = libm::atan2(taup, cl);
    let etap = libm::asinh(sl / libm::hypot(taup, cl));
    let mut xi = xip;
    let mut eta = etap;
    for (j, a) in c.alpha.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xi += a * libm::sin(k * xip) * libm::cosh(k * etap);
        eta += a * libm::cos(k * xip) * libm::sinh(k * etap);
    }
    [c.k0a * eta, c.k0a * xi]
}

/// Inverse of [`tm_forward`]: (latitude, longitude offset) in radians.
fn tm_inverse(x: f64, y: f64) -> (f64, f64) {
    let c = tm_coeffs();
    let xi = y / c.k0a;
    let eta = x / c.k0a;
    let mut xip = xi;
    let mut etap = eta;
    for (j, b) in c.beta.iter().enumerate() {
        let k = 2.0 * (j as f64 + 1.0);
        xip -= b * libm::sin(k * xi) * libm::cosh(k * eta);
        etap -= b * libm::cos(k * xi) * libm::sinh(k * eta);
    }
    let (sxip, cxip) = (libm::sin(xip), libm::cos(xip));
    let shetap = libm::sinh(etap);
    let taup = sxip / libm::hypot(shetap, cxip);
    let lam = libm::atan2(shetap, cxip);
    let e2 = c.e * c.e;
    let e2m = 1.0 - e2;
    let mut tau = taup / e2m;
    for _ in 0..TAU_NEWTON_ITERATIONS {
        let taupi = tau_prime(tau, c.e);
        let dtau = (taup - taupi) / libm::hypot(1.0, taupi) * (1.0 + e2m * tau * tau)
            / (e2m * libm::hypot(1.0, tau));
        tau += dtau;
        if dtau.is_nan() || libm::fabs(dtau) < 1e-15 * libm::fmax(1.0, libm::fabs(tau)) {
            break;
        }
    }
    (libm::atan(tau), lam)
}

/// Spherical Web Mercator (EPSG:3857) metres `[x, y]` of `p`.
/// `Unsupported` beyond |lat| = [`WEB_MERCATOR_MAX_ABS_LAT_DEG`].
pub fn to_web_mercator(p: LatLon) -> Result<[f64; 2]> {
    p.validate()?;
    if libm::fabs(p.lat_deg) > WEB_MERCATOR_MAX_ABS_LAT_DEG {
        return Err(Error::unsupported(
            "latitude",
            format!("{}° is outside Web Mercator's ±{WEB_MERCATOR_MAX_ABS_LAT_DEG}°", p.lat_deg),
        ));
    }
    let phi = p.lat_deg * DEG;
    Ok([WGS84_A_M * p.lon_deg * DEG, WGS84_A_M * libm::asinh(libm::tan(phi))])
}

/// The WGS84 position of Web Mercator (EPSG:3857) metres `[x, y]`; `BadInput`
/// if they are not finite or beyond the square world map (|x|, |y| > π·a).
pub fn from_web_mercator(xy: [f64; 2]) -> Result<LatLon> {
    let lim = core::f64::consts::PI * WGS84_A_M * (1.0 + 1e-12);
    if !xy[0].is_finite()
        || !xy[1].is_finite()
        || libm::fabs(xy[0]) > lim
        || libm::fabs(xy[1]) > lim
    {
        return Err(Error::bad_input(
            "Web Mercator coordinate",
            format!("({}, {}) m is outside the EPSG:3857 world square", xy[0], xy[1]),
        ));
    }
    let lon = (xy[0] / WGS84_A_M / DEG).clamp(-180.0, 180.0);
    let lat = (libm::atan(libm::sinh(xy[1] / WGS84_A_M)) / DEG).clamp(-90.0, 90.0);
    LatLon::new(lat, lon)
}

/// A local metric frame: `[east, north]` metres = UTM minus an origin, in the
/// origin's zone. Up is height above the WGS84 ellipsoid-aligned plane as the
/// caller defines it (this type handles only the horizontal axes).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocalFrame {
    zone: UtmZone,
    origin_easting_m: f64,
    origin_northing_m: f64,
}

impl LocalFrame {
    /// A frame whose origin `[0, 0]` is `origin`, in `origin.zone`.
    pub fn new(origin: Utm) -> Self {
        LocalFrame {
            zone: origin.zone,
            origin_easting_m: origin.easting_m,
            origin_northing_m: origin.northing_m,
        }
    }

    /// A frame whose origin is `p`, in `p`'s standard zone.
    pub fn from_latlon(p: LatLon) -> Result<Self> {
        Ok(Self::new(to_utm(p)?))
    }

    /// The frame's UTM zone.
    pub fn zone(&self) -> UtmZone {
        self.zone
    }

    /// The frame's origin as a UTM coordinate.
    pub fn origin(&self) -> Utm {
        Utm {
            zone: self.zone,
            easting_m: self.origin_easting_m,
            northing_m: self.origin_northing_m,
        }
    }

    /// `[east, north]` metres of `u`; a `u` in another zone is re-projected
    /// into the frame's zone through latitude/longitude first.
    pub fn utm_to_local(&self, u: &Utm) -> Result<[f64; 2]> {
        let u = if u.zone == self.zone { *u } else { to_utm_in(from_utm(u)?, self.zone)? };
        Ok([u.easting_m - self.origin_easting_m, u.northing_m - self.origin_northing_m])
    }

    /// The UTM coordinate (frame zone) of local `[east, north]` metres.
    pub fn local_to_utm(&self, en: [f64; 2]) -> Utm {
        Utm {
            zone: self.zone,
            easting_m: self.origin_easting_m + en[0],
            northing_m: self.origin_northing_m + en[1],
        }
    }

    /// `[east, north]` metres of `p`, projected into the frame's zone.
    pub fn latlon_to_local(&self, p: LatLon) -> Result<[f64; 2]> {
        self.utm_to_local(&to_utm_in(p, self.zone)?)
    }

    /// The WGS84 position of local `[east, north]` metres.
    pub fn local_to_latlon(&self, en: [f64; 2]) -> Result<LatLon> {
        from_utm(&self.local_to_utm(en))
    }
}

/// Planar distance in UTM grid metres between `a` and `b` (the paper's
/// recall metric, spec §7.1); `b` is re-projected into `a`'s zone if they differ.
pub fn planar_distance_m(a: &Utm, b: &Utm) -> Result<f64> {
    let en = LocalFrame::new(*a).utm_to_local(b)?;
    Ok(libm::hypot(en[0], en[1]))
}

/// Mean radius of the WGS84 ellipsoid, (2a + b) / 3, metres.
pub const MEAN_EARTH_RADIUS_M: f64 = 6_371_008.8;

/// Haversine distance between `a` and `b`, metres, on a sphere of
/// [`MEAN_EARTH_RADIUS_M`] (within about 0.5 % of the ellipsoidal distance):
/// for positions too far apart for one UTM zone.
pub fn great_circle_distance_m(a: LatLon, b: LatLon) -> f64 {
    let (p1, p2) = (a.lat_deg.to_radians(), b.lat_deg.to_radians());
    let dp = p2 - p1;
    let dl = (b.lon_deg - a.lon_deg).to_radians();
    let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
    2.0 * MEAN_EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;
    use crate::rng::SplitMix64;

    fn ll(lat: f64, lon: f64) -> LatLon {
        LatLon::new(lat, lon).unwrap()
    }

    #[test]
    fn latlon_validation() {
        assert!(LatLon::new(90.0, 180.0).is_ok());
        assert!(LatLon::new(-90.0, -180.0).is_ok());
        for (a, b) in [(90.1, 0.0), (0.0, 180.5), (f64::NAN, 0.0), (0.0, f64::INFINITY)] {
            assert_eq!(LatLon::new(a, b).unwrap_err().kind(), ErrorKind::BadInput);
        }
        let bad = LatLon { lat_deg: 91.0, lon_deg: 0.0 };
        assert_eq!(to_utm(bad).unwrap_err().kind(), ErrorKind::BadInput);
    }

    #[test]
    fn epsg_round_trip() {
        for n in 1..=60u8 {
            for north in [true, false] {
                let z = UtmZone::new(n, north).unwrap();
                assert_eq!(UtmZone::from_epsg(z.epsg()).unwrap(), z);
            }
        }
        assert_eq!(UtmZone { number: 15, north: true }.epsg(), 32615);
        assert_eq!(UtmZone { number: 33, north: false }.epsg(), 32733);
        for bad in [32600, 32661, 32700, 32761, 4326, 3857, 0] {
            assert_eq!(UtmZone::from_epsg(bad).unwrap_err().kind(), ErrorKind::Unsupported);
        }
        assert!(UtmZone::new(0, true).is_err());
        assert!(UtmZone::new(61, true).is_err());
    }

    #[test]
    fn standard_zones_and_exceptions() {
        let z = |lat, lon| utm_zone_for(ll(lat, lon)).unwrap();
        assert_eq!(z(46.84, -91.99), UtmZone { number: 15, north: true });
        assert_eq!(z(-33.9, 18.4), UtmZone { number: 34, north: false });
        assert_eq!(z(0.0, -180.0).number, 1);
        assert_eq!(z(0.0, 180.0).number, 60);
        assert_eq!(z(0.0, 179.999).number, 60);
        assert_eq!(z(0.0, -174.0).number, 2);
        assert!(z(0.0, 0.0).north);
        assert!(!z(-1e-9, 0.0).north);
        // Norway: 32V widened westwards to 3°E.
        assert_eq!(z(60.0, 5.0).number, 32);
        assert_eq!(z(60.0, 2.999).number, 31);
        assert_eq!(z(55.999, 5.0).number, 31);
        assert_eq!(z(64.0, 5.0).number, 31);
        assert_eq!(z(60.0, 12.0).number, 33);
        // Svalbard: 31X, 33X, 35X, 37X.
        assert_eq!(z(78.0, 8.9).number, 31);
        assert_eq!(z(78.0, 9.0).number, 33);
        assert_eq!(z(78.0, 20.9).number, 33);
        assert_eq!(z(78.0, 21.0).number, 35);
        assert_eq!(z(78.0, 33.0).number, 37);
        assert_eq!(z(78.0, 41.9).number, 37);
        assert_eq!(z(78.0, 42.0).number, 38);
        assert_eq!(z(71.9, 8.0).number, 32);
        assert_eq!(z(84.0, 8.0).number, 31);
        assert_eq!(utm_zone_for(ll(84.01, 0.0)).unwrap_err().kind(), ErrorKind::Unsupported);
        assert_eq!(utm_zone_for(ll(-84.01, 0.0)).unwrap_err().kind(), ErrorKind::Unsupported);
    }

    #[test]
    fn closed_form_points() {
        // On the equator at the central meridian: E = 500 000, N = 0 exactly.
        let u = to_utm(ll(0.0, 3.0)).unwrap();
        assert!((u.easting_m - 500_000.0).abs() < 1e-9 && u.northing_m.abs() < 1e-9);
        // On the central meridian the northing is k0 × the meridian arc; at 45°N
        // the WGS84 meridian arc is 4 984 944.378 m (standard tables).
        let u = to_utm(ll(45.0, 9.0)).unwrap();
        assert!((u.easting_m - 500_000.0).abs() < 1e-9);
        assert!((u.northing_m - 0.9996 * 4_984_944.378).abs() < 1e-3, "{}", u.northing_m);
        // Southern hemisphere mirror: N_south = 10 000 km − N_north, E mirrored.
        let n = to_utm(ll(30.0, 10.0)).unwrap();
        let s = to_utm(ll(-30.0, 8.0)).unwrap();
        assert!((s.northing_m - (10_000_000.0 - n.northing_m)).abs() < 1e-6);
        assert!((s.easting_m - (1_000_000.0 - n.easting_m)).abs() < 1e-6);
        // Brighton Beach reference from pyproj (ground_truth.csv row DJI_0019).
        let u = to_utm(ll(46.84269067, -91.99442728)).unwrap();
        assert_eq!(u.zone.epsg(), 32615);
        assert!(
            (u.easting_m - 576673.090).abs() < 1e-3 && (u.northing_m - 5188173.974).abs() < 1e-3
        );
    }

    #[test]
    fn round_trips_random_and_forced() {
        let mut rng = SplitMix64::new(7);
        for _ in 0..3000 {
            let lat = -84.0 + 168.0 * rng.next_f64();
            let lon = -180.0 + 360.0 * rng.next_f64();
            let p = ll(lat, lon);
            let z = utm_zone_for(p).unwrap();
            let off = (rng.next_f64() * 3.0) as i32 - 1;
            let n = ((i32::from(z.number) - 1 + off).rem_euclid(60) + 1) as u8;
            let forced = UtmZone { number: n, north: rng.next_f64() < 0.5 };
            for zone in [z, forced] {
                let u = match to_utm_in(p, zone) {
                    Ok(u) => u,
                    Err(e) => {
                        assert_eq!(e.kind(), ErrorKind::Unsupported);
                        continue;
                    }
                };
                let q = from_utm(&u).unwrap();
                assert!((q.lat_deg - lat).abs() < 1e-10, "{p:?} {zone} {q:?}");
                let dlon = wrap_lon_deg(q.lon_deg - lon);
                assert!(dlon.abs() < 1e-10, "{p:?} {zone} {q:?}");
            }
        }
    }

    #[test]
    fn forced_zone_limits_and_wrap() {
        // Longitude −179 in zone 60 (CM 177°E) is 4° east of the meridian.
        let u = to_utm_in(ll(10.0, -179.0), UtmZone { number: 60, north: true }).unwrap();
        let v = to_utm_in(ll(10.0, 173.0), UtmZone { number: 60, north: true }).unwrap();
        assert!((u.easting_m - 500_000.0 + (v.easting_m - 500_000.0)).abs() < 1e-6);
        assert!((from_utm(&u).unwrap().lon_deg + 179.0).abs() < 1e-10);
        let far = to_utm_in(ll(10.0, 30.0), UtmZone { number: 1, north: true });
        assert_eq!(far.unwrap_err().kind(), ErrorKind::Unsupported);
        let bad =
            Utm { zone: UtmZone { number: 31, north: true }, easting_m: f64::NAN, northing_m: 0.0 };
        assert_eq!(from_utm(&bad).unwrap_err().kind(), ErrorKind::BadInput);
        let bad =
            Utm { zone: UtmZone { number: 31, north: true }, easting_m: 9e6, northing_m: 0.0 };
        assert_eq!(from_utm(&bad).unwrap_err().kind(), ErrorKind::BadInput);
        let polar =
            Utm { zone: UtmZone { number: 31, north: true }, easting_m: 5e5, northing_m: 9.9e6 };
        assert_eq!(from_utm(&polar).unwrap_err().kind(), ErrorKind::Unsupported);
        let bad_zone =
            Utm { zone: UtmZone { number: 0, north: true }, easting_m: 5e5, northing_m: 0.0 };
        assert!(from_utm(&bad_zone).is_err());
    }

    #[test]
    fn hemisphere_edge_is_continuous() {
        let north = UtmZone { number: 31, north: true };
        let a = to_utm_in(ll(1e-7, 3.5), north).unwrap();
        let b = to_utm_in(ll(-1e-7, 3.5), north).unwrap();
        assert!(b.northing_m < 0.0 && a.northing_m > 0.0);
        assert!(planar_distance_m(&a, &b).unwrap() < 0.03);
        let b_std = to_utm(ll(-1e-7, 3.5)).unwrap();
        assert!(!b_std.zone.north);
        assert!((planar_distance_m(&a, &b_std).unwrap() - 0.0221).abs() < 1e-3);
    }

    #[test]
    fn local_frame_and_distance() {
        let o = ll(60.4032, 22.4621);
        let f = LocalFrame::from_latlon(o).unwrap();
        assert_eq!(f.zone(), UtmZone { number: 34, north: true });
        let en = f.latlon_to_local(o).unwrap();
        assert!(en[0].abs() < 1e-9 && en[1].abs() < 1e-9);
        let p = f.local_to_latlon([120.0, -45.0]).unwrap();
        let back = f.latlon_to_local(p).unwrap();
        assert!((back[0] - 120.0).abs() < 1e-6 && (back[1] + 45.0).abs() < 1e-6);
        let u = f.local_to_utm([3.0, 4.0]);
        assert!((planar_distance_m(&f.origin(), &u).unwrap() - 5.0).abs() < 1e-9);
        // A point near a zone edge given in the neighbouring zone.
        let q = ll(60.0, 23.99);
        let in35 = to_utm_in(q, UtmZone { number: 35, north: true }).unwrap();
        let in34 = to_utm_in(q, f.zone()).unwrap();
        let a = f.utm_to_local(&in35).unwrap();
        let b = f.utm_to_local(&in34).unwrap();
        assert!((a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
        assert!(planar_distance_m(&in34, &in35).unwrap() < 1e-6);
    }

    #[test]
    fn web_mercator_round_trip() {
        let xy = to_web_mercator(ll(0.0, 180.0)).unwrap();
        assert!((xy[0] - 20_037_508.342_789_244).abs() < 1e-6 && xy[1].abs() < 1e-9);
        let xy = to_web_mercator(ll(WEB_MERCATOR_MAX_ABS_LAT_DEG, 0.0)).unwrap();
        assert!((xy[1] - 20_037_508.342_789_244).abs() < 1e-3);
        let p = from_web_mercator(to_web_mercator(ll(55.54, 38.25)).unwrap()).unwrap();
        assert!((p.lat_deg - 55.54).abs() < 1e-12 && (p.lon_deg - 38.25).abs() < 1e-12);
        assert!(to_web_mercator(ll(86.0, 0.0)).is_err());
        assert!(from_web_mercator([f64::NAN, 0.0]).is_err());
        assert!(from_web_mercator([0.0, 3e7]).is_err());
    }
}
