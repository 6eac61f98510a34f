// A test double of the WASM `Localizer` for the page (`node tests/e2e/run.mjs --mock`), used only
// with `?mock=1` in a build made with SKYLOC_WEB_MOCK=1: www/src/worker.js imports it there, and
// the default build leaves it out entirely. It follows the same contract (tiles / tile_image /
// regions / locate with progress and error kinds) so the page can be worked on without the WASM
// engine. It does not localize anything: it reads the photo's EXIF GPS and reports a point near
// it (clearly labelled engine "mock" in the page).
//
// What it reports is derived deterministically from the photo's bytes (an FNV hash) and EXIF,
// so a batch gives the page every kind of row: `captured` is the EXIF DateTimeOriginal, `photo_gps`
// the EXIF GPS, the fix lies 0–2.8 m from it (`gps_error_m` is that distance), the covariance
// varies with the hash, and one photo in four by the hash is refused (not_localized for too few
// inliers, the engine's own wording, saying it is the mock's refusal) — on the 12 Brighton photos
// that is DJI_0030 alone.
//
// Like the real engine it reports `camera` (intrinsics with the photo's width/height),
// `photo_gsd_m`, the footprint, and `best_tile_matches` {tile_id, name, pairs: [[photo_x, photo_y,
// tile_x, tile_y], …]}: points spread over the photo, carried through its footprint onto the best
// tile's pixels (80 pairs for a fix, 9 for a refusal). Its tiles have `width_px`/`height_px`
// 512 × 512 while their images are 128 px, as a bundle's display images are smaller than its tiles.

import { readImageInfo, readExifGps, readExifCaptured } from '../../www/src/image-info.js';

const REGION = { name: 'Brighton Beach (mock)', south: 46.8415, west: -91.9955, north: 46.8437, east: -91.9925 };
const GRID = 8;
/** The mock tiles' pixel size (their images are 128 px: a quarter of it). */
const TILE_PX = 512;
/** The mock camera's focal length for a 4000 px wide photo (DJI Phantom 4-like). */
const FOCAL_4000 = 2340;
const MAX_PIXELS = 100e6;

let tileImages = null;

function tileCorners(i, j) {
  const dLat = (REGION.north - REGION.south) / GRID;
  const dLon = (REGION.east - REGION.west) / GRID;
  const n = REGION.north - i * dLat;
  const s = n - dLat;
  const w = REGION.west + j * dLon;
  const e = w + dLon;
  return [
    [n, w],
    [n, e],
    [s, e],
    [s, w],
  ];
}

/** Draws the mock tiles once (async: OffscreenCanvas encoding is async). */
export async function prepareMock() {
  if (tileImages) return;
  tileImages = [];
  for (let k = 0; k < GRID * GRID; k++) {
    const i = Math.floor(k / GRID);
    const j = k % GRID;
    const c = new OffscreenCanvas(128, 128);
    const g = c.getContext('2d');
    const hue = (i * 37 + j * 61) % 360;
    g.fillStyle = `hsl(${hue} 30% 45%)`;
    g.fillRect(0, 0, 128, 128);
    g.strokeStyle = 'rgba(255,255,255,0.5)';
    g.strokeRect(0.5, 0.5, 127, 127);
    g.fillStyle = 'white';
    g.font = '16px sans-serif';
    g.fillText(`mock ${k}`, 10, 68);
    const blob = await c.convertToBlob({ type: 'image/png' });
    tileImages.push(new Uint8Array(await blob.arrayBuffer()));
  }
}

function busy(ms) {
  const end = performance.now() + ms;
  while (performance.now() < end) {
    /* simulate synchronous WASM work */
  }
}

function hash32(bytes) {
  let h = 2166136261;
  const step = Math.max(1, Math.floor(bytes.length / 4096));
  for (let i = 0; i < bytes.length; i += step) {
    h ^= bytes[i];
    h = Math.imul(h, 16777619) >>> 0;
  }
  return h >>> 0;
}

/** `n` pairs [photo_x, photo_y, tile_x, tile_y]: photo points (a hash-seeded sequence) through the footprint (TL, TR, BR, BL) onto `tile`'s pixels. */
function matchPairs(seed, n, w, h, footprint, tile) {
  const [tl, tr, br, bl] = footprint;
  const [[north, west], , [south, east]] = tile.corners;
  const out = [];
  let x = seed >>> 0 || 1;
  const rnd = () => {
    x ^= x << 13;
    x ^= x >>> 17;
    x ^= x << 5;
    return (x >>> 0) / 4294967296;
  };
  for (let k = 0; k < 20000 && out.length < n; k++) {
    const u = rnd();
    const v = rnd();
    // Bilinear through the four corners (exact for the mock's flat, rectangular footprint).
    const lat = (1 - v) * ((1 - u) * tl[0] + u * tr[0]) + v * ((1 - u) * bl[0] + u * br[0]);
    const lon = (1 - v) * ((1 - u) * tl[1] + u * tr[1]) + v * ((1 - u) * bl[1] + u * br[1]);
    const tx = ((lon - west) / (east - west)) * TILE_PX;
    const ty = ((north - lat) / (north - south)) * TILE_PX;
    if (tx < 0 || ty < 0 || tx >= TILE_PX || ty >= TILE_PX) continue;
    const r2 = (q) => Math.round(q * 100) / 100;
    out.push([r2(u * w), r2(v * h), r2(tx), r2(ty)]);
  }
  return out;
}

function offset(lat, lon, east, north) {
  const R = 6378137;
  return [lat + (north / R) * (180 / Math.PI), lon + (east / (R * Math.cos((lat * Math.PI) / 180))) * (180 / Math.PI)];
}

function distanceM(a, b) {
  const R = 6371008.8;
  const p1 = (a[0] * Math.PI) / 180;
  const p2 = (b[0] * Math.PI) / 180;
  const dp = p2 - p1;
  const dl = ((b[1] - a[1]) * Math.PI) / 180;
  const h = Math.sin(dp / 2) ** 2 + Math.cos(p1) * Math.cos(p2) * Math.sin(dl / 2) ** 2;
  return 2 * R * Math.asin(Math.sqrt(h));
}

const TRAP = new TextEncoder().encode('SKYLOC_MOCK_TRAP');

function containsTrap(bytes) {
  outer: for (let i = 0; i + TRAP.length <= Math.min(bytes.length, 1 << 16); i++) {
    for (let k = 0; k < TRAP.length; k++) if (bytes[i + k] !== TRAP[k]) continue outer;
    return true;
  }
  return false;
}

export class MockLocalizer {
  constructor(_model, _bundle) {
    this.scale = Number(self.__skylocMockScale || 1);
    this._tiles = [];
    for (let k = 0; k < GRID * GRID; k++) {
      const c = tileCorners(Math.floor(k / GRID), k % GRID);
      this._tiles.push({
        id: k,
        name: `mock_${String(k).padStart(2, '0')}`,
        region: REGION.name,
        corners: c,
        centre: [(c[0][0] + c[2][0]) / 2, (c[0][1] + c[2][1]) / 2],
        image_mime: 'image/png',
        width_px: TILE_PX,
        height_px: TILE_PX,
      });
    }
  }

  tiles() {
    return this._tiles.map((t) => ({ ...t }));
  }

  tile_image(id) {
    if (!tileImages || !tileImages[id]) throw new Error(`bad_input: no tile ${id}`);
    return tileImages[id];
  }

  regions() {
    return [{ name: REGION.name, bounds: [[REGION.south, REGION.west], [REGION.north, REGION.east]], tiles: GRID * GRID }];
  }

  locate(bytes, progress, _heightVeto) {
    const t0 = performance.now();
    const timings = {};
    const stage = (name, total, ms) => {
      const s = performance.now();
      for (let d = 1; d <= total; d++) {
        busy((ms * this.scale) / total);
        progress({ stage: name, done: d, total, elapsed_ms: performance.now() - t0 });
      }
      timings[name] = performance.now() - s;
    };
    if (containsTrap(bytes)) throw new WebAssembly.RuntimeError('unreachable');
    const info = readImageInfo(bytes);
    if (!info.format) throw new Error('bad_input: not a JPEG or PNG image');
    if (info.error) throw new Error(`bad_input: ${info.error}`);
    if (info.width * info.height > MAX_PIXELS) {
      throw new Error(`limits: the image is ${info.width} × ${info.height} px (${((info.width * info.height) / 1e6).toFixed(0)} MP); at most 100 MP`);
    }
    if (info.format === 'jpeg' && !info.complete) throw new Error('bad_input: the JPEG is truncated (no end-of-image marker)');
    stage('decode', 1, 120);
    const gps = info.format === 'jpeg' ? readExifGps(bytes) : null;
    const captured = info.format === 'jpeg' ? readExifCaptured(bytes) : null;
    stage('features', 1, 250);
    stage('global', 1, 150);
    stage('rerank', 50, 300);
    stage('pnp', 1, 40);
    timings.total = performance.now() - t0;

    const h = hash32(bytes);
    const ranked = this._tiles
      .map((t) => ({ t, d: gps ? distanceM(t.centre, [gps.lat, gps.lon]) : (h % 97) + t.id }))
      .sort((a, b) => a.d - b.d);
    const global_top50 = ranked.slice(0, 50).map((r, i) => ({ tile_id: r.t.id, rank: i + 1, distance: 0.6 + i * 0.01 }));
    const refused = gps && (h >>> 16) % 4 === 0;
    const focal = (FOCAL_4000 * info.width) / 4000;
    const camera = { fx: focal, fy: focal, cx: (info.width - 1) / 2, cy: (info.height - 1) / 2, width: info.width, height: info.height };
    const height = 40;
    const photo_gsd_m = height / focal;
    const e = ((h & 0xff) / 255 - 0.5) * 4;
    const n = (((h >> 8) & 0xff) / 255 - 0.5) * 4;
    const [lat, lon] = gps ? offset(gps.lat, gps.lon, e, n) : [null, null];
    const heading = 45;
    const hw = (height * info.width) / 2 / focal;
    const hh = (height * info.height) / 2 / focal;
    const th = (heading * Math.PI) / 180;
    const footprint = gps
      ? [[-hw, hh], [hw, hh], [hw, -hh], [-hw, -hh]].map(([x, y]) => {
        const ee = x * Math.cos(th) + y * Math.sin(th);
        const nn = -x * Math.sin(th) + y * Math.cos(th);
        return offset(lat, lon, ee, nn);
      })
      : null;
    const best = this._tiles[global_top50[0].tile_id];
    const best_tile_matches = footprint
      ? { tile_id: best.id, name: best.name, pairs: matchPairs(h, refused ? 9 : 80, info.width, info.height, footprint, best) }
      : null;
    if (!gps || refused) {
      return {
        status: 'not_localized',
        reason: gps
          ? 'the camera pose is not trustworthy: too few inliers: needed 12, got 9 (mock engine: refused one photo in four, chosen by a hash of its bytes)'
          : 'mock engine: the photo has no GPS to imitate a fix with',
        lat: null, lon: null, height_m: null, heading_deg: null, inliers: gps ? 9 : 3,
        covariance_m2: null, footprint: null,
        top5: global_top50.slice(0, 5).map((g, i) => ({ tile_id: g.tile_id, rank: i + 1, global_rank: g.rank, score: 0.1, inliers: i ? 3 : 9 })),
        global_top50, photo_gps: gps ? { lat: gps.lat, lon: gps.lon, alt_m: gps.alt_m } : null, gps_error_m: null,
        captured, camera, photo_gsd_m: gps ? photo_gsd_m : null, best_tile_matches, timings_ms: timings,
      };
    }
    return {
      status: 'localized',
      reason: null,
      lat, lon, height_m: height, heading_deg: heading, inliers: 120 + (h % 50),
      covariance_m2: [[4.0 * (1 + ((h >>> 24) & 0xf) / 8), 1.2], [1.2, 2.25 * (1 + ((h >>> 28) & 0xf) / 8)]],
      footprint,
      top5: global_top50.slice(0, 5).map((g, i) => ({ tile_id: g.tile_id, rank: i + 1, global_rank: g.rank, score: 0.9 - i * 0.1, inliers: 80 - i * 10 })),
      global_top50,
      photo_gps: { lat: gps.lat, lon: gps.lon, alt_m: gps.alt_m },
      gps_error_m: distanceM([lat, lon], [gps.lat, gps.lon]),
      captured,
      camera,
      photo_gsd_m,
      best_tile_matches,
      timings_ms: timings,
    };
  }
}
