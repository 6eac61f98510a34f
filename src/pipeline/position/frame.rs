//! The metric ground frame a pose is solved in.

use crate::error::{Error, Result, ResultExt};
use crate::geo::georef::{Crs, TileGeoref};
use crate::geo::projection::{LatLon, LocalFrame};

use super::estimate::CrsPosition;

/// The metric east/north/up frame a pose is solved in, centred near the
/// photo so the solver sees small numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroundFrame {
    /// Grid metres of one UTM zone around a geographic origin; tiles of any
    /// geographic CRS (UTM of any zone, EPSG:4326, Web Mercator) lift into it.
    Geographic(LocalFrame),
    /// The metres of a [`Crs::LocalMetric`] CRS minus `origin`; only tiles in
    /// that CRS lift into it, and it has no latitude/longitude.
    Unanchored {
        /// Local CRS `[x, y]` of the frame's origin, metres.
        origin: [f64; 2],
    },
}

impl GroundFrame {
    /// The frame centred on `tile`'s centre.
    pub fn centred_on(tile: &TileGeoref) -> Result<GroundFrame> {
        if tile.transform.crs == Crs::LocalMetric {
            return Ok(GroundFrame::Unanchored {
                origin: tile.transform.pixel_to_crs(tile.centre_pixel()),
            });
        }
        let c = tile.centre_latlon().with_context(|| format!("tile {}", tile.name))?;
        Ok(GroundFrame::Geographic(LocalFrame::from_latlon(c)?))
    }

    /// `[east, north]` metres of pixel `px` of `tile`. `Unsupported` when the
    /// tile's CRS cannot be expressed in this frame (a local CRS in a
    /// geographic frame or the reverse).
    pub fn pixel_to_local(&self, tile: &TileGeoref, px: [f64; 2]) -> Result<[f64; 2]> {
        match self {
            GroundFrame::Geographic(f) => tile.transform.pixel_to_local(f, px),
            GroundFrame::Unanchored { origin } if tile.transform.crs == Crs::LocalMetric => {
                let xy = tile.transform.pixel_to_crs(px);
                Ok([xy[0] - origin[0], xy[1] - origin[1]])
            }
            GroundFrame::Unanchored { .. } => Err(Error::unsupported(
                format!("tile {}", tile.name),
                "a geographic tile cannot be pooled with tiles of a local metric CRS",
            )),
        }
    }

    /// WGS84 position of local `[east, north]`; `None` for an unanchored frame.
    pub fn local_to_latlon(&self, en: [f64; 2]) -> Result<Option<LatLon>> {
        match self {
            GroundFrame::Geographic(f) => f.local_to_latlon(en).map(Some),
            GroundFrame::Unanchored { .. } => Ok(None),
        }
    }

    /// Local `[east, north]` in `tile`'s CRS coordinates (inverse of
    /// [`GroundFrame::pixel_to_local`] followed by the tile's pixel → CRS).
    pub fn local_to_crs(&self, tile: &TileGeoref, en: [f64; 2]) -> Result<CrsPosition> {
        let crs = tile.transform.crs;
        let xy = match self {
            GroundFrame::Geographic(f) => {
                let px = tile.transform.local_to_pixel(f, en)?;
                tile.transform.pixel_to_crs(px)
            }
            GroundFrame::Unanchored { origin } => [en[0] + origin[0], en[1] + origin[1]],
        };
        Ok(CrsPosition { crs, x: xy[0], y: xy[1] })
    }
}

/// The georeference of caller tile id `id`; a [`Error::BadInput`] naming
/// the id when `tiles` has none.
pub(super) fn georef_of(tiles: &[TileGeoref], id: usize) -> Result<&TileGeoref> {
    tiles.get(id).ok_or_else(|| {
        Error::bad_input("reranked candidates", format!("tile id {id} has no georeference"))
    })
}

/// A tile pixel lifted to the ground plane of `frame`: `(east, north, 0)` metres.
pub fn lift_to_ground(tile: &TileGeoref, frame: &GroundFrame, px: [f64; 2]) -> Result<[f64; 3]> {
    let [e, n] = frame.pixel_to_local(tile, px)?;
    Ok([e, n, 0.0])
}
