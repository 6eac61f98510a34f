// The result as GeoJSON (RFC 7946: [lon, lat] order, WGS84).
import { ellipsePoints, offsetLatLon, CONFIDENCE } from './geo.js';

const ring = (latlons) => {
  const r = latlons.map(([la, lo]) => [lo, la]);
  if (r.length) r.push(r[0]);
  return r;
};

/** FeatureCollection: fix point, 95 % ellipse, footprint, photo GPS, top-5 tiles. */
export function toGeoJSON(report, tiles, meta) {
  const features = [];
  const r = report;
  if (r.status === 'localized' && Number.isFinite(r.lat)) {
    features.push({
      type: 'Feature',
      geometry: { type: 'Point', coordinates: [r.lon, r.lat] },
      properties: {
        kind: 'fix', ...meta, status: r.status, height_m: r.height_m, heading_deg: r.heading_deg, inliers: r.inliers,
        covariance_m2: r.covariance_m2, gps_error_m: r.gps_error_m, timings_ms: r.timings_ms,
      },
    });
    const ell = ellipsePoints(r.covariance_m2, CONFIDENCE.k95);
    if (ell) {
      features.push({
        type: 'Feature',
        geometry: { type: 'Polygon', coordinates: [ring(ell.map(([e, n]) => offsetLatLon(r.lat, r.lon, e, n)))] },
        properties: { kind: 'uncertainty_ellipse', confidence: 0.95 },
      });
    }
    if (Array.isArray(r.footprint)) {
      features.push({ type: 'Feature', geometry: { type: 'Polygon', coordinates: [ring(r.footprint)] }, properties: { kind: 'footprint' } });
    }
  } else {
    features.push({ type: 'Feature', geometry: null, properties: { kind: 'fix', ...meta, status: r.status, reason: r.reason } });
  }
  if (r.photo_gps) {
    features.push({
      type: 'Feature',
      geometry: { type: 'Point', coordinates: [r.photo_gps.lon, r.photo_gps.lat] },
      properties: { kind: 'photo_gps', alt_m: r.photo_gps.alt_m },
    });
  }
  for (const c of r.top5 || []) {
    const t = tiles.get(c.tile_id);
    if (!t) continue;
    features.push({
      type: 'Feature',
      geometry: { type: 'Polygon', coordinates: [ring(t.corners)] },
      properties: { kind: 'top5_tile', name: t.name, ...c },
    });
  }
  return { type: 'FeatureCollection', features };
}
