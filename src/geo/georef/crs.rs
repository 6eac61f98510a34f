//! The coordinate reference systems a reference tile may be georeferenced in.

use crate::error::{excerpt, Error, Result};
use crate::geo::projection::{self, LatLon, UtmZone};

/// The coordinate reference system of a [`GeoTransform`](super::GeoTransform).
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

pub(super) fn no_anchor() -> Error {
    Error::unsupported(
        "CRS LOCAL",
        "a local metric frame has no geographic anchor, so it has no latitude/longitude or UTM position; \
         use pixel_to_crs for its metres",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;
    use crate::geo::georef::tile::fixtures::utm15;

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
}
