// What to expect after a failed locate, in plain words (a pure module: no DOM, no page state;
// checked in Node by tests/e2e/run.mjs `unitChecks`).
//
// advise(report, {error, regions, storedRegions, photoSize}) → null | {step, label, text, tries}
//   report: a not-localized report (null for an error); a localized one gives null.
//   error: the error message (`kind: …`) when the locate failed outright.
//   regions: the active regions ({bounds: [[s, w], [n, e]], bundle?}; `window.__skyloc.regions`).
//   storedRegions: the user's stored regions (records with `id`, `bounds`, `sides_m`, `active`;
//     `window.__skyloc.storedRegions`); those among the active ones give the tile sides.
//   photoSize: [width, height] of the upright photo when the report has no `camera`.
// step: 'decode' | 'global' | 'rerank' | 'trust' | 'engine'; label: the step in words;
// text: what went wrong; tries: what the user can do about it (may be empty).

export const STEP_LABEL = {
  decode: 'decoding the photo',
  global: 'finding similar tiles (global search)',
  rerank: 'matching points with tiles (rerank)',
  trust: 'checking the pose (trust)',
  engine: 'the engine itself',
};

/** A photo's footprint may differ from the region's tile side by this factor before it is advice. */
export const SIDE_RATIO = 1.5;

const TRY = {
  sharper: 'A sharper, less blurred photo, or one with more texture (roads, buildings, field edges; not just water, sand or treetops).',
  takeoff: 'If the drone took off from a hill, a roof or a boat, above or below the photographed ground: tick “The take-off was not at the photographed ground\'s level” under the drop zone and drop the photo again.',
  region: 'Open, build or switch on a region in the Regions card.',
  again: 'Drop the photo again; if it fails the same way, the file may be damaged.',
  otherFile: 'A JPEG or PNG photo straight from the camera (not a screenshot, a RAW file or a resized copy).',
  smaller: 'A photo of at most 100 megapixels and 64 MiB.',
};

function haversineM(a, b) {
  const R = 6371008.8;
  const d = Math.PI / 180;
  const h = Math.sin(((b[0] - a[0]) * d) / 2) ** 2 + Math.cos(a[0] * d) * Math.cos(b[0] * d) * Math.sin(((b[1] - a[1]) * d) / 2) ** 2;
  return 2 * R * Math.asin(Math.min(1, Math.sqrt(h)));
}

/** Distance (m) from `p` [lat, lon] to the box `[[s, w], [n, e]]` (0 inside). */
export function distanceToBoundsM(p, [[s, w], [n, e]]) {
  const lat = Math.min(Math.max(p[0], s), n);
  const lon = Math.min(Math.max(p[1], w), e);
  return haversineM(p, [lat, lon]);
}

const km = (m) => (m < 10000 ? (m / 1000).toFixed(1) : (m / 1000).toFixed(0));

/** The photo's own GPS outside every active region: the try, or null. */
function outsideTry(report, regions) {
  const g = report && report.photo_gps;
  if (!g || !Number.isFinite(g.lat) || !Number.isFinite(g.lon)) return null;
  const boxes = regions.map((r) => r.bounds).filter(Array.isArray);
  if (!boxes.length) return null;
  const d = Math.min(...boxes.map((b) => distanceToBoundsM([g.lat, g.lon], b)));
  if (!(d > 50)) return null;
  return `Open or build a region that covers the photo: its own GPS lies ${km(d)} km outside every active region.`;
}

/** The photo's ground footprint side (m): its GSD × its shorter side, or null. */
export function footprintSideM(report, photoSize) {
  const gsd = report && report.photo_gsd_m;
  const c = report && report.camera;
  const size = c && c.width > 0 && c.height > 0 ? [c.width, c.height] : photoSize;
  if (!(gsd > 0) || !Array.isArray(size) || !(size[0] > 0) || !(size[1] > 0)) return null;
  return gsd * Math.min(size[0], size[1]);
}

/** Tile sides (m) of the stored regions among the active ones. */
function activeSides(regions, storedRegions) {
  const activeIds = new Set(regions.map((r) => r.bundle).filter(Boolean));
  const sides = [];
  for (const s of storedRegions) {
    const on = activeIds.size ? activeIds.has(s.id) : s.active !== false;
    if (on && Array.isArray(s.sides_m)) sides.push(...s.sides_m.filter((x) => x > 0));
  }
  return sides;
}

const roundSide = (m) => (m < 100 ? Math.round(m) : Math.round(m / 10) * 10);

/** The tile side try when the active regions' sides all differ from the footprint by > ×1.5, or null. */
function sideTry(report, regions, storedRegions, photoSize) {
  const f = footprintSideM(report, photoSize);
  const sides = activeSides(regions, storedRegions);
  if (!f || !sides.length) return null;
  if (sides.some((s) => Math.max(s / f, f / s) <= SIDE_RATIO)) return null;
  return `Build the region with a tile side near this photo's footprint (about ${roundSide(f)} m; its tiles are ${sides.map((s) => `${roundSide(s)} m`).join(', ')}).`;
}

const num = (s) => (s === undefined ? null : Number(s));

/** The engine's "not trustworthy" reason (what follows the colon) in plain words, with its tries. */
function trustAdvice(why, ctx) {
  let m;
  if ((m = /too few inliers: needed (\d+), got (\d+)/.exec(why))) {
    return { text: `The best camera pose agreed with only ${m[2]} matched points; at least ${m[1]} are needed to trust it.`, tries: [ctx.outside, ctx.side, TRY.sharper] };
  }
  if ((m = /too few correspondences: needed (\d+), got (\d+)/.exec(why))) {
    return { text: `Only ${m[2]} points of the photo matched the tiles; at least ${m[1]} are needed to solve a pose.`, tries: [ctx.outside, ctx.side, TRY.sharper] };
  }
  if ((m = /too few reference tiles confirm it: needed (\d+), got (\d+)/.exec(why))) {
    return {
      text: `Only ${m[2]} reference tile${num(m[2]) === 1 ? '' : 's'} confirmed the pose; ${m[1]} are needed, since one tile alone can agree by chance or by a repeated pattern.`,
      tries: [ctx.outside, ctx.side, 'A photo taken from higher up, or less zoomed in, so that it covers more of the region.'],
    };
  }
  if ((m = /its height (\d+) m disagrees with the photo's recorded (\d+) m/.exec(why))) {
    return { text: `The pose puts the camera ${m[1]} m above the ground, but the photo records ${m[2]} m above its take-off point, so the fix was refused for its height.`, tries: [TRY.takeoff] };
  }
  if ((m = /its heading (\d+)° is (\d+)° from the photo's recorded yaw axis (\d+)°/.exec(why))) {
    return { text: `The pose's heading (${m[1]}°) is ${m[2]}° from the direction the photo records (${m[3]}°), so the fix was refused.`, tries: [ctx.outside, 'A photo whose camera metadata is intact (not edited or re-saved by another program).'] };
  }
  return { text: `The camera pose found does not hold up: ${why}.`, tries: [ctx.outside, ctx.side, TRY.sharper] };
}

/** Advice for a not-localized `report` or a failed locate (`error`); null for a fix. */
export function advise(report, { error = null, regions = [], storedRegions = [], photoSize = null } = {}) {
  if (report && report.status === 'localized') return null;
  const ctx = {
    outside: outsideTry(report, regions),
    side: sideTry(report, regions, storedRegions, photoSize),
  };
  const out = (step, text, tries) => ({ step, label: STEP_LABEL[step], text, tries: [...new Set(tries.filter(Boolean))] });
  if (!report) {
    const msg = String(error || '');
    const kind = (/^([a-z_]+):/.exec(msg) || [])[1] || '';
    if (/regions?: none is active/.test(msg)) return out('global', 'No region is switched on, so there are no tiles to search.', [TRY.region]);
    if (/too few matches/.test(msg)) return out('rerank', 'Too few points of the photo matched any tile.', [TRY.sharper]);
    if (kind === 'limits') return out('decode', 'The photo is larger than the page can process safely.', [TRY.smaller]);
    if (kind === 'bad_input' || kind === 'unsupported') return out('decode', 'The file could not be read as a photo.', [TRY.otherFile]);
    if (kind === 'internal') return out('engine', 'The engine stopped while working on this photo; it was restarted.', [TRY.again]);
    return out('engine', msg || 'The locate failed.', [TRY.again]);
  }
  const reason = String(report.reason || '');
  let m;
  if ((m = /the camera pose is not trustworthy: (.*)$/s.exec(reason))) {
    const t = trustAdvice(m[1], ctx);
    return out('trust', t.text, t.tries);
  }
  if (/no reference tile shares enough consistent matches/.test(reason) || /too few matches/.test(reason)) {
    // With the photo outside every region, the similar tiles found cannot be of its place.
    if (ctx.outside) return out('global', 'The photo was taken outside the active regions, so none of the similar tiles found shows its place.', [ctx.outside, TRY.region]);
    return out('rerank', 'No tile of the active regions shared enough consistent points with the photo.', [ctx.side, TRY.sharper]);
  }
  if (/regions?: none is active/.test(reason)) return out('global', 'No region is switched on, so there are no tiles to search.', [TRY.region]);
  if (/decod/.test(reason)) return out('decode', reason, [TRY.otherFile]);
  // Anything else: the search ran but found no place to trust.
  return out('rerank', reason ? `The photo could not be placed: ${reason}.` : 'The photo could not be placed on the map.', [ctx.outside, ctx.side, TRY.sharper]);
}
