// The inlier matches of a result, on demand: a dialog with a canvas, the photo (downscaled) on the
// left, its best reranked tile's image on the right, a line per RANSAC inlier pair (at most
// MAX_LINES drawn), and the legend "N inlier matches with TILE".
//
// The report's `best_tile_matches` is null or {tile_id, name, pairs: [[photo_x, photo_y, tile_x,
// tile_y], …]}: photo pixels of the upright photo (the report's frame), tile pixels of the tile in
// the bundle. The tile image the map shows may be a smaller rendering of the tile, so tile pixels
// are scaled by its width over the tile's pixel width (`width_px` of the tile, from the worker's
// tile list). A batch job keeps a packed copy (`packMatches`); `matchPairs` reads either form.
//
// Test hook: the canvas `#matches-canvas` carries data-lines (lines drawn) and data-total (N).

import { $, el } from './dom.js';
import { app } from './state.js';

/** At most this many match lines are drawn (and kept in a batch job's summary). */
export const MAX_LINES = 300;
/** Height of the two images on the canvas (px), before fitting the width. */
const PANEL_HEIGHT = 380;
/** Widest the canvas gets (px). */
const PANEL_MAX_WIDTH = 1100;
const GAP = 12;

/** `count` indices spread evenly over 0…n−1 (all of them when n ≤ count). */
export function spreadIndices(n, count) {
  if (n <= count) return Array.from({ length: n }, (_, i) => i);
  return Array.from({ length: count }, (_, i) => Math.floor((i * n) / count));
}

/** A compact copy of `best_tile_matches` for a batch job: at most `cap` pairs, in a Float32Array. */
export function packMatches(m, cap = MAX_LINES) {
  if (!m || !Array.isArray(m.pairs)) return m ?? null;
  const idx = spreadIndices(m.pairs.length, cap);
  const flat = new Float32Array(idx.length * 4);
  idx.forEach((k, i) => flat.set(m.pairs[k].slice(0, 4), i * 4));
  return { tile_id: m.tile_id, name: m.name, total: m.pairs.length, packed: flat };
}

/** Either form of `best_tile_matches` as {total, count, pair(i) → [px, py, tx, ty]}, or null. */
export function matchPairs(m) {
  if (!m) return null;
  if (m.packed) return { total: m.total, count: m.packed.length / 4, pair: (i) => Array.from(m.packed.subarray(i * 4, i * 4 + 4)) };
  if (!Array.isArray(m.pairs)) return null;
  return { total: m.pairs.length, count: m.pairs.length, pair: (i) => m.pairs[i] };
}

/** `best_tile_matches` with plain arrays again (for a download of a batch job's report). */
export function unpackMatches(m) {
  const p = matchPairs(m);
  if (!p || !m.packed) return m;
  return { tile_id: m.tile_id, name: m.name, pairs: Array.from({ length: p.count }, (_, i) => p.pair(i)), pairs_total: p.total };
}

/**
 * The tile's pixel size [w, h]: its `width_px`/`height_px`, else the matches' own extent rounded up
 * (a fallback for an engine whose tile list does not give it), else the image's size `img`.
 */
export function tilePixelSize(tile, m, img) {
  if (tile && tile.width_px > 0 && tile.height_px > 0) return [tile.width_px, tile.height_px];
  if (m && m.tile_width_px > 0 && m.tile_height_px > 0) return [m.tile_width_px, m.tile_height_px];
  const p = matchPairs(m);
  let mx = 0;
  let my = 0;
  for (let i = 0; p && i < p.count; i++) {
    const q = p.pair(i);
    mx = Math.max(mx, q[2]);
    my = Math.max(my, q[3]);
  }
  const [iw, ih] = img || [0, 0];
  // Matches beyond the image's own size mean the tile has more pixels than its rendering.
  if (iw > 0 && ih > 0 && (mx > iw || my > ih)) {
    const k = Math.max(mx / iw, my / ih);
    return [iw * k, ih * k];
  }
  return iw > 0 && ih > 0 ? [iw, ih] : [Math.max(1, mx), Math.max(1, my)];
}

/** The tile record and its map image URL for matches `m` of a job (by id in the job's set, checked by name). */
function tileOf(job, m) {
  const byId = (job.tiles || app.tiles).get(m.tile_id);
  const sameNow = app.tiles.get(m.tile_id);
  let t = sameNow && (!m.name || sameNow.name === m.name) ? sameNow : null;
  if (!t && m.name) for (const x of app.tiles.values()) if (x.name === m.name) t = x;
  return { tile: t || byId || null, url: t && app.tileImageUrls ? app.tileImageUrls.get(t.id) : null };
}

function loadImage(url) {
  return new Promise((resolve) => {
    if (!url) return resolve(null);
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => resolve(null);
    img.src = url;
  });
}

function dialog() {
  let d = $('matches-dialog');
  if (d) return d;
  d = el(
    'dialog',
    { id: 'matches-dialog', class: 'matches', 'aria-labelledby': 'matches-legend' },
    el('div', { class: 'matches-head' }, el('p', { id: 'matches-legend' }), el('button', { type: 'button', id: 'matches-close', text: 'Close', onclick: () => d.close() })),
    el('canvas', { id: 'matches-canvas', width: 10, height: 10, 'aria-describedby': 'matches-note' }),
    el('p', { id: 'matches-note', class: 'muted' }),
  );
  document.body.append(d);
  return d;
}

/**
 * Opens the matches dialog of `job` (its report's `best_tile_matches`); `photo`: a promise of the
 * downscaled photo ({canvas, width, height} or null; ./photo-image.js).
 */
export async function openMatches(job, photo) {
  const r = job.report;
  const m = r && r.best_tile_matches;
  const p = matchPairs(m);
  if (!p) return;
  const d = dialog();
  const cv = $('matches-canvas');
  const legend = $('matches-legend');
  const { tile, url } = tileOf(job, m);
  const tileName = m.name || (tile && tile.name) || `tile ${m.tile_id}`;
  legend.textContent = `${p.total} inlier matches with ${tileName}`;
  $('matches-note').textContent = `${job.name} (left) and the tile (right).${p.total > MAX_LINES ? ` ${MAX_LINES} of the ${p.total} lines are drawn.` : ''}${p.count < Math.min(p.total, MAX_LINES) ? ` This photo ran in a batch: ${p.count} of them were kept.` : ''}`;
  delete cv.dataset.lines;
  cv.dataset.total = String(p.total);
  if (!d.open) d.showModal();

  const [shot, img] = await Promise.all([photo, loadImage(url)]);
  const cam = r.camera;
  const photoSize = shot ? [shot.width, shot.height] : cam && cam.width > 0 ? [cam.width, cam.height] : [4, 3];
  const imgSize = img ? [img.naturalWidth, img.naturalHeight] : null;
  const [tw, th] = tilePixelSize(tile, m, imgSize);
  // Both images at one height, then the whole fitted to the widest canvas.
  let pw = (PANEL_HEIGHT * photoSize[0]) / photoSize[1];
  let tdw = (PANEL_HEIGHT * tw) / th;
  let h = PANEL_HEIGHT;
  const k = Math.min(1, (PANEL_MAX_WIDTH - GAP) / (pw + tdw));
  pw *= k;
  tdw *= k;
  h *= k;
  cv.width = Math.round(pw + GAP + tdw);
  cv.height = Math.round(h);
  const g = cv.getContext('2d');
  g.fillStyle = '#eef1f4';
  g.fillRect(0, 0, cv.width, cv.height);
  if (shot) g.drawImage(shot.canvas, 0, 0, pw, h);
  else blank(g, 0, 0, pw, h, 'photo not available here');
  const tx0 = pw + GAP;
  if (img) g.drawImage(img, tx0, 0, tdw, h);
  else blank(g, tx0, 0, tdw, h, 'tile image not loaded yet');
  // Photo pixels → canvas: by the drawn width over the photo's width; tile pixels: by the drawn
  // width over the tile's pixel width (= image width / tile width, then image → canvas).
  const sp = pw / photoSize[0];
  const sty = h / th;
  const stx = tdw / tw;
  const idx = spreadIndices(p.count, MAX_LINES);
  g.lineWidth = 1;
  for (const [j, i] of idx.entries()) {
    const [px, py, qx, qy] = p.pair(i);
    g.strokeStyle = `hsl(${(j * 137.5) % 360} 90% 55% / 0.85)`;
    g.beginPath();
    g.moveTo(px * sp, py * sp);
    g.lineTo(tx0 + qx * stx, qy * sty);
    g.stroke();
  }
  cv.dataset.lines = String(idx.length);
}

function blank(g, x, y, w, h, text) {
  g.fillStyle = '#d6dbe1';
  g.fillRect(x, y, w, h);
  g.fillStyle = '#5b6470';
  g.font = '13px sans-serif';
  g.fillText(text, x + 8, y + 20);
}
