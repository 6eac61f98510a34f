// The result panel (the `#fix` hook, the report, downloads) and the list of earlier photos. A
// fix has the controls of its photo on the map (show/hide, opacity); a failed photo says which
// step failed and what to try (./advice.js); a report with inlier matches has "Show matches"
// (./matches.js).

import { ellipsePoints, CONFIDENCE } from './geo.js';
import { toGeoJSON } from './export.js';
import { $, el, fmt } from './dom.js';
import { app } from './state.js';
import { drawResult, hasPhotoOverlay, photoView, setPhotoOpacity, setPhotoVisible } from './map.js';
import { advise } from './advice.js';
import { matchPairs, openMatches, unpackMatches } from './matches.js';
import { shownPhoto } from './photo-image.js';

/** The pipeline stages the worker reports, in order, with their labels. */
export const STAGES = [
  ['decode', 'Decode photo'],
  ['features', 'Network (features)'],
  ['global', 'Global retrieval'],
  ['rerank', 'Rerank'],
  ['pnp', 'PnP fix'],
];

const KIND_TEXT = {
  bad_input: 'This file could not be read as a photo',
  unsupported: 'This kind of photo is not supported',
  limits: 'The photo is too large to process safely',
  internal: 'Something went wrong inside the engine',
  too_few_matches: 'Not enough matching features',
};

export function explainError(msg) {
  const m = /^([a-z_]+):\s*(.*)$/s.exec(msg || '');
  if (m && KIND_TEXT[m[1]]) {
    // The engine's own text may repeat the kind ("bad_input: bad input: photo: photo: …").
    let rest = m[2].replace(/^(bad[ _]input|unsupported|limits?( exceeded)?|internal( error)?):\s*/i, '');
    rest = rest.replace(/^(\w[\w ]*): \1: /, '$1: ');
    return { kind: m[1], text: `${KIND_TEXT[m[1]]}: ${rest}` };
  }
  return { kind: 'error', text: msg || 'unknown error' };
}

/** Puts an error on the `#fix` hook (for `job`, or for the page when null). */
export function setFixError(job, message) {
  const fix = $('fix');
  if (job) {
    fix.dataset.job = String(job.id);
    fix.dataset.name = job.name;
  }
  fix.dataset.status = 'error';
  fix.dataset.message = message;
  delete fix.dataset.lat;
  delete fix.dataset.lon;
  fix.textContent = '';
}

/**
 * Shows a finished job in the result panel, on the `#fix` hook and on the map; `fit: false`
 * keeps the map's view (a batch's results as they come).
 */
export function show(job, { fit = true } = {}) {
  app.shown = job;
  for (const li of $('history').children) li.classList.toggle('selected', li.dataset.job === String(job.id));
  for (const tr of $('flight-rows').children) {
    const on = tr.dataset.job === String(job.id);
    tr.classList.toggle('selected', on);
    if (on) tr.setAttribute('aria-current', 'true');
    else tr.removeAttribute('aria-current');
  }
  const fix = $('fix');
  const body = $('result-body');
  body.replaceChildren();
  body.classList.remove('muted');
  if (job.status === 'error' || job.status === 'cancelled') {
    for (const k of Object.keys(fix.dataset)) delete fix.dataset[k];
    if (job.status === 'cancelled') {
      fix.dataset.job = String(job.id);
      fix.dataset.name = job.name;
      fix.dataset.status = 'cancelled';
    } else setFixError(job, job.error);
    const ex = explainError(job.error);
    body.append(el('h2', { text: job.name }), el('p', { class: `status status-${job.status}`, text: job.status === 'cancelled' ? 'Cancelled' : `Error (${ex.kind})` }), el('p', { class: 'reason', text: job.status === 'cancelled' ? 'The run was stopped; the engine was restarted.' : ex.text }));
    if (job.status === 'error') body.append(...adviceNodes(adviceFor(job)));
    drawResult(null);
    return;
  }
  const r = job.report;
  for (const k of Object.keys(fix.dataset)) delete fix.dataset[k];
  fix.dataset.job = String(job.id);
  fix.dataset.name = job.name;
  fix.dataset.status = r.status;
  if (r.status === 'localized') {
    fix.dataset.lat = String(r.lat);
    fix.dataset.lon = String(r.lon);
  }
  if (Number.isFinite(r.gps_error_m)) fix.dataset.gpsErrorM = String(r.gps_error_m);
  if (r.reason) fix.dataset.reason = r.reason;

  body.append(el('h2', { text: job.name }));
  if (app.engine === 'mock') body.append(el('p', { class: 'warn', text: 'MOCK engine: this is not a real localization.' }));
  if (r.status === 'localized') {
    const ll = `${fmt(r.lat, 7)}, ${fmt(r.lon, 7)}`;
    body.append(
      el('p', { class: 'status status-localized', text: 'Localized' }),
      el(
        'dl',
        { class: 'kv' },
        el('dt', { text: 'Latitude, longitude' }),
        el('dd', {}, el('span', { class: 'mono', id: 'latlon', text: ll }), ' ', el('button', { type: 'button', class: 'small', onclick: () => copyText(ll), text: 'Copy' })),
        el('dt', { text: 'Height above ground' }),
        el('dd', { text: `${fmt(r.height_m, 1)} m` }),
        el('dt', { text: 'Heading' }),
        el('dd', { text: `${fmt(r.heading_deg, 1)}° (clockwise from north)` }),
        ...(Number.isFinite(r.tilt_deg) ? [el('dt', { text: 'Tilt from nadir' }), el('dd', { text: `${fmt(r.tilt_deg, 1)}°` })] : []),
        el('dt', { text: 'Inliers' }),
        el('dd', { text: `${r.inliers ?? '—'}${Number.isFinite(r.correspondences) ? ` of ${r.correspondences} correspondences` : ''}${Number.isFinite(r.rmse_px) ? `, RMSE ${fmt(r.rmse_px, 2)} px` : ''}` }),
        ...(Number.isFinite(r.confirming_tiles) ? [el('dt', { text: 'Confirmed by' }), el('dd', { text: `${r.confirming_tiles} reference tiles${r.rival ? ` (strongest disagreeing tile: ${r.rival.inliers} inliers)` : ''}${r.competing_tiles > 0 ? `; ${r.competing_tiles} tile${r.competing_tiles > 1 ? 's' : ''} put the photo elsewhere, and the ellipse spans ${r.competing_tiles > 1 ? 'them' : 'it'}` : ''}` })] : []),
        el('dt', { text: 'Uncertainty (95 %)' }),
        el('dd', { text: ellipseText(r.covariance_m2) }),
        ...(r.photo_gps
          ? [el('dt', { text: "Photo's own GPS" }), el('dd', { text: `${fmt(r.photo_gps.lat, 7)}, ${fmt(r.photo_gps.lon, 7)} — fix is ${fmt(r.gps_error_m, 1)} m away` })]
          : []),
      ),
    );
    if (hasPhotoOverlay(r) && job.file) body.append(photoControls());
  } else {
    body.append(
      el('p', { class: 'status status-not_localized', text: 'Not localized' }),
      el('p', { class: 'reason', text: plainReason(r.reason) }),
      ...adviceNodes(adviceFor(job)),
      el(
        'dl',
        { class: 'kv' },
        el('dt', { text: 'Inliers' }),
        el('dd', { text: `${r.inliers ?? '—'}${Number.isFinite(r.correspondences) ? ` of ${r.correspondences} correspondences` : ''}` }),
        ...(Array.isArray(r.approximate) ? [el('dt', { text: 'Coarse hint' }), el('dd', { text: `${fmt(r.approximate[0], 6)}, ${fmt(r.approximate[1], 6)} (best tile's centre, not a fix)` })] : []), ...(r.photo_gps ? [el('dt', { text: "Photo's own GPS" }), el('dd', { text: `${fmt(r.photo_gps.lat, 7)}, ${fmt(r.photo_gps.lon, 7)}` })] : [])),
    );
  }
  if (r.distortion) body.append(el('p', { class: 'lens', text: "The photo was dewarped by the lens calibration in its DJI metadata (DewarpData) before matching." }));
  for (const n of Array.isArray(r.notes) ? r.notes : []) body.append(el('p', { class: 'lens', text: n }));
  const t = r.timings_ms || {};
  body.append(
    el('details', {}, el('summary', { text: `Timings: ${fmt(t.total, 0)} ms in the engine${job.wall_ms ? `, ${fmt(job.wall_ms, 0)} ms wall` : ''}` }), el('table', { class: 'timings' }, ...STAGES.map(([k, label]) => el('tr', {}, el('td', { text: label }), el('td', { class: 'mono', text: `${fmt(t[k], 1)} ms` }))))),
    el(
      'details',
      {},
      el('summary', { text: 'Reranked top-5' }),
      el('ol', {}, ...(r.top5 || []).map((c) => el('li', { text: `${c.name ?? app.tiles.get(c.tile_id)?.name ?? c.tile_id} — ${c.inliers} inliers${Number.isFinite(c.matches) ? ` / ${c.matches} matches` : ''}${Number.isFinite(c.rotation_deg) && c.rotation_deg ? `, view rotated ${fmt(c.rotation_deg, 0)}°` : ''}, score ${fmt(c.score, 3)} (global #${c.global_rank})` }))),
    ),
    el(
      'div',
      { class: 'actions' },
      el('button', { type: 'button', onclick: () => download(job, 'json'), text: 'Download JSON' }),
      el('button', { type: 'button', onclick: () => download(job, 'geojson'), text: 'Download GeoJSON' }),
      matchPairs(r.best_tile_matches)?.total > 0 ? el('button', { type: 'button', id: 'show-matches', onclick: () => openMatches(job, shownPhoto(job)), text: 'Show matches' }) : null,
    ),
  );
  drawResult(job, fit);
}

function plainReason(reason) {
  const base = 'The photo could not be placed on the map';
  if (!reason) return `${base}.`;
  return `${base}: ${reason}.`;
}

/** The advice for a failed job (./advice.js), from its report or error and the page's regions. */
export function adviceFor(job) {
  const info = job.info && job.info.width > 0 ? [job.info.width, job.info.height] : null;
  return advise(job.report || null, { error: job.error || null, regions: app.regions || [], storedRegions: app.storedRegions || [], photoSize: info });
}

/** The advice in words, for a tooltip: "What failed: … You can try: …". */
export function adviceText(a) {
  if (!a) return '';
  return `What failed: ${a.label}. ${a.text}${a.tries.length ? `\nYou can try:\n${a.tries.map((t) => `• ${t}`).join('\n')}` : ''}`;
}

/** The advice as the card's "What failed" line and "You can try" list. */
function adviceNodes(a) {
  if (!a) return [];
  const out = [el('p', { class: 'advice-step', 'data-step': a.step }, el('strong', { text: 'What failed: ' }), `${a.label}. ${a.text}`)];
  if (a.tries.length) out.push(el('div', { class: 'advice-tries' }, el('strong', { text: 'You can try:' }), el('ul', {}, ...a.tries.map((t) => el('li', { text: t })))));
  return out;
}

/** The show/hide switch and opacity slider of the photo drawn at its fix. */
function photoControls() {
  const v = photoView();
  const pct = Math.round(v.opacity * 100);
  const out = el('output', { id: 'photo-opacity-value', for: 'photo-opacity', text: `${pct} %` });
  const range = el('input', { type: 'range', id: 'photo-opacity', min: 0, max: 100, step: 1, value: pct, 'aria-valuetext': `${pct} %` });
  range.addEventListener('input', () => {
    const p = Number(range.value);
    setPhotoOpacity(p / 100);
    out.textContent = `${p} %`;
    range.setAttribute('aria-valuetext', `${p} %`);
  });
  const box = el('input', { type: 'checkbox', id: 'photo-show', checked: v.visible });
  box.addEventListener('change', () => setPhotoVisible(box.checked));
  return el(
    'fieldset',
    { class: 'photo-controls' },
    el('legend', { text: 'Photo on the map' }),
    el('label', {}, box, ' Show the photo at its fix'),
    el('label', { for: 'photo-opacity' }, 'Opacity (0–100 %)'),
    el('span', { class: 'photo-opacity-row' }, range, out),
  );
}

function ellipseText(cov) {
  const ax = ellipsePoints(cov, CONFIDENCE.k95, true);
  if (!ax) return '—';
  return `± ${fmt(ax.major, 1)} m × ${fmt(ax.minor, 1)} m (axis at ${fmt(ax.bearing, 0)}° from north)`;
}

async function copyText(s) {
  try {
    await navigator.clipboard.writeText(s);
    flash('Copied');
  } catch {
    const r = document.createRange();
    r.selectNodeContents($('latlon'));
    getSelection().removeAllRanges();
    getSelection().addRange(r);
    flash('Selected — press Ctrl+C');
  }
}

function flash(text) {
  const f = el('div', { class: 'flash', text });
  document.body.append(f);
  setTimeout(() => f.remove(), 1500);
}

function download(job, kind) {
  const meta = { file: job.name, engine: app.engine, generated: new Date().toISOString(), wall_ms: job.wall_ms };
  // A photo run in a batch keeps a summary of its report (no global top-50, views, places).
  if (job.report.summary) meta.report_summary_only = true;
  const report = job.report.best_tile_matches && job.report.best_tile_matches.packed ? { ...job.report, best_tile_matches: unpackMatches(job.report.best_tile_matches) } : job.report;
  const data = kind === 'json' ? { ...meta, report } : toGeoJSON(report, app.tiles, meta);
  const blob = new Blob([JSON.stringify(data, null, 2)], { type: kind === 'json' ? 'application/json' : 'application/geo+json' });
  const url = URL.createObjectURL(blob);
  const a = el('a', { href: url, download: `${job.name.split('/').pop().replace(/\.[^.]*$/, '')}.skyloc.${kind}` });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

/** Adds a job to the list of photos (newest first). */
export function addHistory(job) {
  const ul = $('history');
  if (ul.firstElementChild && ul.firstElementChild.classList.contains('muted')) ul.replaceChildren();
  const li = el('li', { 'data-job': job.id, tabindex: 0, role: 'button' });
  li.addEventListener('click', () => job.status !== 'queued' && job.status !== 'running' && show(job));
  li.addEventListener('keydown', (e) => (e.key === 'Enter' || e.key === ' ') && li.click());
  job.li = li;
  ul.prepend(li);
  updateHistory(job);
}

/** Redraws a job's entry in the list of photos. */
export function updateHistory(job) {
  const li = job.li;
  if (!li) return;
  li.replaceChildren();
  if (job.thumb) li.append(el('img', { src: job.thumb, alt: '', class: 'thumb' }));
  let detail = job.status;
  if (job.report && job.report.status === 'localized') {
    detail = `localized ${fmt(job.report.lat, 5)}, ${fmt(job.report.lon, 5)}`;
    if (Number.isFinite(job.report.gps_error_m)) detail += ` · ${fmt(job.report.gps_error_m, 1)} m from GPS`;
  } else if (job.status === 'error') detail = explainError(job.error).kind;
  li.append(el('span', { class: 'mono', text: job.name }), el('span', { class: `badge status-${job.status}`, text: detail }));
}
