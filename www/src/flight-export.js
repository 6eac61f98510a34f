// A flight's fixes as CSV, GeoJSON, KML 2.2 and GPX 1.1. Pure functions, no DOM: the page and the
// end-to-end test (Node) import them alike.
//
// Input: fix records, one per finished photo,
//   {photo, captured, status, lat, lon, height_m, heading_deg, covariance_m2, inliers,
//    photo_gps: {lat, lon}|null, gps_error_m, reason}
// where status ∈ {localized, not_localized, error}, captured is `YYYY-MM-DDTHH:MM:SS` (EXIF
// DateTimeOriginal: camera local time, no zone) or null, covariance_m2 is [[ee, en], [ne, nn]] m²,
// and absent values are null. Every function orders the records by capture time (`byCapture`).
// Only localized records become points; the CSV has a row for every record, GeoJSON a feature
// with a null geometry for the others.

/** The CSV header, in this order (the native `skyloc locate --csv` writes the same columns). */
export const CSV_COLUMNS = [
  'photo', 'captured', 'status', 'latitude_deg', 'longitude_deg', 'height_m', 'heading_deg',
  'sigma_east_m', 'sigma_north_m', 'inliers', 'gnss_latitude_deg', 'gnss_longitude_deg',
  'error_to_gnss_m', 'reason',
];

const num = (x, d) => (typeof x === 'number' && Number.isFinite(x) ? x.toFixed(d) : '');
const deg8 = (x) => num(x, 8);
const m3 = (x) => num(x, 3);
const finite = (x) => typeof x === 'number' && Number.isFinite(x);

/** Capture-time order; records without a time come after those with one; ties by photo name. */
export function byCapture(a, b) {
  const ca = a.captured || '';
  const cb = b.captured || '';
  if (ca !== cb) {
    if (!ca) return 1;
    if (!cb) return -1;
    return ca < cb ? -1 : 1;
  }
  return a.photo < b.photo ? -1 : a.photo > b.photo ? 1 : 0;
}

/** The records in capture-time order (a copy). */
export function ordered(records) {
  return [...records].sort(byCapture);
}

/** The records that are localized fixes with a finite position, in capture-time order. */
export function fixesOf(records) {
  return ordered(records).filter((r) => r.status === 'localized' && finite(r.lat) && finite(r.lon));
}

/** One-sigma east and north in metres: square roots of the covariance's diagonal (null if absent). */
export function sigmas(cov) {
  const ok = Array.isArray(cov) && Array.isArray(cov[0]) && Array.isArray(cov[1]) && finite(cov[0][0]) && finite(cov[1][1]) && cov[0][0] >= 0 && cov[1][1] >= 0;
  return ok ? { east: Math.sqrt(cov[0][0]), north: Math.sqrt(cov[1][1]) } : { east: null, north: null };
}

/** An RFC 4180 field: quoted when it holds a comma, a quote or a line break; quotes doubled. */
export function csvField(v) {
  const s = v === null || v === undefined ? '' : String(v);
  return /[",\r\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
}

/** All records as CSV: the header, then one row per record; `\n` line ends. */
export function toCsv(records) {
  const lines = [CSV_COLUMNS.join(',')];
  for (const r of ordered(records)) {
    const fix = r.status === 'localized';
    const s = fix ? sigmas(r.covariance_m2) : { east: null, north: null };
    const gps = r.photo_gps || {};
    const row = [
      r.photo, r.captured || '', r.status,
      fix ? deg8(r.lat) : '', fix ? deg8(r.lon) : '', fix ? m3(r.height_m) : '', fix ? num(r.heading_deg, 2) : '',
      m3(s.east), m3(s.north), Number.isInteger(r.inliers) ? String(r.inliers) : '',
      deg8(gps.lat), deg8(gps.lon), fix ? m3(r.gps_error_m) : '', r.reason || '',
    ];
    lines.push(row.map(csvField).join(','));
  }
  return lines.join('\n') + '\n';
}

/** The properties a fix carries in GeoJSON and KML (null where unknown). */
function fixProperties(r) {
  const s = sigmas(r.covariance_m2);
  const pick = (x) => (finite(x) ? x : null);
  return {
    photo: r.photo,
    captured: r.captured || null,
    status: r.status,
    height_m: pick(r.height_m),
    heading_deg: pick(r.heading_deg),
    sigma_east_m: pick(s.east),
    sigma_north_m: pick(s.north),
    inliers: Number.isInteger(r.inliers) ? r.inliers : null,
    gnss_latitude_deg: pick(r.photo_gps && r.photo_gps.lat),
    gnss_longitude_deg: pick(r.photo_gps && r.photo_gps.lon),
    error_to_gnss_m: pick(r.gps_error_m),
  };
}

/**
 * GeoJSON (RFC 7946, [lon, lat]): a Point per localized fix, a feature with a null geometry for
 * each other record (with its reason), and the track as a LineString when there are two fixes or more.
 */
export function toGeoJSON(records, meta = {}) {
  const features = [];
  const fixes = fixesOf(records);
  for (const r of ordered(records)) {
    if (fixes.includes(r)) {
      features.push({ type: 'Feature', geometry: { type: 'Point', coordinates: [r.lon, r.lat] }, properties: { kind: 'fix', ...fixProperties(r) } });
    } else {
      features.push({ type: 'Feature', geometry: null, properties: { kind: 'fix', ...fixProperties(r), reason: r.reason || null } });
    }
  }
  if (fixes.length >= 2) {
    features.push({
      type: 'Feature',
      geometry: { type: 'LineString', coordinates: fixes.map((r) => [r.lon, r.lat]) },
      properties: { kind: 'track', order: 'capture time, then photo name', photos: fixes.map((r) => r.photo) },
    });
  }
  return { type: 'FeatureCollection', ...(Object.keys(meta).length ? { skyloc: meta } : {}), features };
}

/** Text safe inside XML elements and attribute values. */
export function xmlEscape(v) {
  return String(v ?? '').replace(/[<>&"']/g, (c) => ({ '<': '&lt;', '>': '&gt;', '&': '&amp;', '"': '&quot;', "'": '&apos;' })[c]);
}

/** A short plain description of a fix: capture time, height, one-sigma, error to GNSS. */
function describe(r) {
  const p = fixProperties(r);
  const parts = [];
  if (p.captured) parts.push(`captured ${p.captured} (camera time)`);
  if (p.height_m !== null) parts.push(`height ${p.height_m.toFixed(1)} m above ground`);
  if (p.sigma_east_m !== null) parts.push(`sigma ${p.sigma_east_m.toFixed(2)} m east, ${p.sigma_north_m.toFixed(2)} m north`);
  if (p.error_to_gnss_m !== null) parts.push(`${p.error_to_gnss_m.toFixed(2)} m from the photo's GNSS`);
  return parts.join('; ');
}

/** KML 2.2: a Placemark (Point, ExtendedData) per localized fix and one LineString track. */
export function toKml(records, title = 'skyloc flight') {
  const fixes = fixesOf(records);
  const out = ['<?xml version="1.0" encoding="UTF-8"?>', '<kml xmlns="http://www.opengis.net/kml/2.2">', '<Document>', `<name>${xmlEscape(title)}</name>`];
  for (const r of fixes) {
    const data = Object.entries(fixProperties(r))
      .filter(([k, v]) => v !== null && k !== 'photo')
      .map(([k, v]) => `<Data name="${k}"><value>${xmlEscape(v)}</value></Data>`)
      .join('');
    out.push(`<Placemark><name>${xmlEscape(r.photo)}</name><description>${xmlEscape(describe(r))}</description><ExtendedData>${data}</ExtendedData><Point><coordinates>${deg8(r.lon)},${deg8(r.lat)}</coordinates></Point></Placemark>`);
  }
  if (fixes.length >= 2) {
    out.push(`<Placemark><name>Track</name><LineString><tessellate>1</tessellate><coordinates>${fixes.map((r) => `${deg8(r.lon)},${deg8(r.lat)}`).join(' ')}</coordinates></LineString></Placemark>`);
  }
  out.push('</Document>', '</kml>');
  return out.join('\n') + '\n';
}

/**
 * GPX 1.1: a waypoint per localized fix and one track segment through them. `<ele>` holds the
 * fix's height above the photographed ground (not above sea level). No `<time>`: EXIF capture
 * times carry no zone and GPX wants UTC, so the camera time goes into `<desc>`.
 */
export function toGpx(records, title = 'skyloc flight') {
  const fixes = fixesOf(records);
  const pt = (tag, r, withName) => {
    const ele = finite(r.height_m) ? `<ele>${m3(r.height_m)}</ele>` : '';
    const name = withName ? `<name>${xmlEscape(r.photo)}</name>` : '';
    const desc = describe(r);
    return `<${tag} lat="${deg8(r.lat)}" lon="${deg8(r.lon)}">${ele}${name}${desc ? `<desc>${xmlEscape(desc)}</desc>` : ''}</${tag}>`;
  };
  const out = ['<?xml version="1.0" encoding="UTF-8"?>', '<gpx version="1.1" creator="skyloc" xmlns="http://www.topografix.com/GPX/1/1">', `<metadata><name>${xmlEscape(title)}</name></metadata>`];
  for (const r of fixes) out.push(pt('wpt', r, true));
  out.push(`<trk><name>${xmlEscape(title)}</name><trkseg>`);
  for (const r of fixes) out.push(pt('trkpt', r, true));
  out.push('</trkseg></trk>', '</gpx>');
  return out.join('\n') + '\n';
}

/** The four formats by key: file extension, MIME type, and the function that writes them. */
export const FORMATS = {
  csv: { ext: 'csv', mime: 'text/csv', label: 'CSV', write: (recs) => toCsv(recs) },
  geojson: { ext: 'geojson', mime: 'application/geo+json', label: 'GeoJSON', write: (recs, meta) => JSON.stringify(toGeoJSON(recs, meta), null, 1) + '\n' },
  kml: { ext: 'kml', mime: 'application/vnd.google-earth.kml+xml', label: 'KML', write: (recs) => toKml(recs) },
  gpx: { ext: 'gpx', mime: 'application/gpx+xml', label: 'GPX', write: (recs) => toGpx(recs) },
};
