// Small geometry helpers for drawing: local east/north metres around a point ↔ WGS84, the
// uncertainty ellipse of a 2×2 east/north covariance, great-circle distance, rank colours.

const R_WGS84 = 6378137;
const DEG = Math.PI / 180;

/** Scale factors k for a 2-D Gaussian: P(inside k-sigma ellipse) = 1 − exp(−k²/2). */
export const CONFIDENCE = {
  /** 95 %: sqrt(chi²₂(0.95)) = sqrt(5.991). */
  k95: Math.sqrt(5.991464547107979),
  /** The "2-sigma" ellipse holds 86.5 %. */
  k2sigma: 2,
};

/** The point `east`, `north` metres from (lat, lon), on a local sphere tangent (fine at ≤ km). */
export function offsetLatLon(lat, lon, east, north) {
  return [lat + north / R_WGS84 / DEG, lon + east / (R_WGS84 * Math.cos(lat * DEG)) / DEG];
}

/** Haversine distance between [lat, lon] points in metres (mean Earth radius). */
export function distanceM(a, b) {
  const R = 6371008.8;
  const p1 = a[0] * DEG;
  const p2 = b[0] * DEG;
  const h = Math.sin((p2 - p1) / 2) ** 2 + Math.cos(p1) * Math.cos(p2) * Math.sin(((b[1] - a[1]) * DEG) / 2) ** 2;
  return 2 * R * Math.asin(Math.min(1, Math.sqrt(h)));
}

/**
 * The k-scaled ellipse of covariance [[ee, en], [ne, nn]] (m², east/north) as 72 [east, north]
 * offsets in metres, or with `axesOnly` its semi-axes {major, minor} in metres and the major axis
 * bearing (degrees clockwise from north). null when the covariance is missing or not a
 * finite positive semi-definite matrix.
 */
export function ellipsePoints(cov, k, axesOnly = false) {
  if (!Array.isArray(cov) || cov.length !== 2 || !Array.isArray(cov[0]) || !Array.isArray(cov[1])) return null;
  const a = cov[0][0];
  const b = (cov[0][1] + cov[1][0]) / 2;
  const c = cov[1][1];
  if (![a, b, c].every(Number.isFinite)) return null;
  const mid = (a + c) / 2;
  const rad = Math.hypot((a - c) / 2, b);
  const l1 = mid + rad;
  const l2 = mid - rad;
  if (!(l1 >= 0) || l2 < -1e-9 * Math.max(1, l1)) return null;
  const theta = 0.5 * Math.atan2(2 * b, a - c);
  const s1 = k * Math.sqrt(Math.max(l1, 0));
  const s2 = k * Math.sqrt(Math.max(l2, 0));
  if (axesOnly) {
    let bearing = 90 - theta / DEG;
    bearing = ((bearing % 180) + 180) % 180;
    return { major: s1, minor: s2, bearing };
  }
  const pts = [];
  for (let i = 0; i < 72; i++) {
    const t = (i / 72) * 2 * Math.PI;
    const x = s1 * Math.cos(t);
    const y = s2 * Math.sin(t);
    pts.push([x * Math.cos(theta) - y * Math.sin(theta), x * Math.sin(theta) + y * Math.cos(theta)]);
  }
  return pts;
}

/** A colour for rank 1..n: yellow (best) → purple (worst), viridis-like. */
export function rankColour(rank, n) {
  const t = Math.min(1, Math.max(0, (rank - 1) / Math.max(1, n - 1)));
  const stops = [
    [253, 231, 37],
    [94, 201, 98],
    [33, 145, 140],
    [59, 82, 139],
    [68, 1, 84],
  ];
  const x = t * (stops.length - 1);
  const i = Math.min(stops.length - 2, Math.floor(x));
  const f = x - i;
  const c = stops[i].map((v, j) => Math.round(v + f * (stops[i + 1][j] - v)));
  return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
}
