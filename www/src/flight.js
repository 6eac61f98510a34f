// The Flight card: a table with one row per photo on the page (name, capture time, status, error
// to the photo's own GNSS, reason), the counts, the track of the localized fixes on the map, the
// exports of all fixes (CSV, GeoJSON, KML, GPX: ./flight-export.js), and Clear. Clicking a row
// shows that photo's result. The card appears once the page holds two photos or more.
//
// `#flight` carries data-total / data-final / data-localized (the counts) for tests.

import { $, el, fmt } from './dom.js';
import { app } from './state.js';
import { adviceFor, adviceText, show } from './panel.js';
import { packMatches } from './matches.js';
import { drawFlight, fitFlight } from './map.js';
import { FORMATS, fixesOf, ordered } from './flight-export.js';

/** The report fields a batch job keeps (the table, the track, the exports and the result card). */
const KEEP = [
  'status', 'reason', 'lat', 'lon', 'height_m', 'heading_deg', 'tilt_deg', 'pose_model', 'inliers',
  'correspondences', 'rmse_px', 'covariance_m2', 'footprint', 'approximate', 'top5', 'rival',
  'confirming_tiles', 'competing_tiles', 'photo_gps', 'gps_error_m', 'captured', 'intrinsics',
  'distortion', 'notes', 'photo_gsd_m', 'camera', 'timings_ms',
];

/**
 * A report without its bulky parts (global top-50, views, places, …), marked `summary: true`;
 * its inlier matches packed (at most the pairs the matches panel draws, in a Float32Array).
 */
export function compactReport(r) {
  const out = { summary: true };
  for (const k of KEEP) if (k in r) out[k] = r[k];
  if (r.best_tile_matches) out.best_tile_matches = packMatches(r.best_tile_matches);
  return out;
}

const FINAL = new Set(['localized', 'not_localized', 'error', 'cancelled']);
const STATUS_TEXT = { queued: 'queued', running: 'running', localized: 'localized', not_localized: 'not localized', error: 'error', cancelled: 'cancelled' };

/** Refresh the map and counts at most this often while a batch runs (ms). */
const REDRAW_MS = 250;

/** The capture time of a job: the report's, else the page's EXIF read, else null. */
const capturedOf = (job) => (job.report && job.report.captured) || job.captured || null;

/** The export record of a finished job (see flight-export.js), or null while it waits or runs. */
export function recordOf(job) {
  if (!FINAL.has(job.status)) return null;
  const r = job.report;
  const base = { id: job.id, photo: job.name, captured: capturedOf(job) };
  if (!r) {
    return { ...base, status: 'error', lat: null, lon: null, height_m: null, heading_deg: null, covariance_m2: null, inliers: null, photo_gps: null, gps_error_m: null, reason: job.error || job.status };
  }
  const fix = r.status === 'localized';
  return {
    ...base,
    status: fix ? 'localized' : 'not_localized',
    lat: fix ? r.lat : null,
    lon: fix ? r.lon : null,
    height_m: fix ? r.height_m : null,
    heading_deg: fix ? r.heading_deg : null,
    covariance_m2: fix ? r.covariance_m2 : null,
    inliers: Number.isInteger(r.inliers) ? r.inliers : null,
    photo_gps: r.photo_gps ? { lat: r.photo_gps.lat, lon: r.photo_gps.lon } : null,
    gps_error_m: fix && Number.isFinite(r.gps_error_m) ? r.gps_error_m : null,
    reason: r.reason || '',
  };
}

/** The finished photos' records. */
export function flightRecords() {
  return app.jobs.map(recordOf).filter(Boolean);
}

const median = (xs) => {
  const v = xs.filter(Number.isFinite).sort((a, b) => a - b);
  if (!v.length) return null;
  const m = v.length >> 1;
  return v.length % 2 ? v[m] : (v[m - 1] + v[m]) / 2;
};

let timer = null;
let wasBusy = false;

/** Wires the export and Clear buttons. */
export function initFlight() {
  for (const [key, f] of Object.entries(FORMATS)) {
    $('flight-actions').append(el('button', { type: 'button', 'data-format': key, 'aria-label': `Download all fixes as ${f.label}`, onclick: () => download(key), text: f.label }));
  }
  $('flight-clear').addEventListener('click', clearFinished);
}

/** Adds a job's row to the table. */
export function addFlightRow(job) {
  const tr = el('tr', { 'data-job': job.id });
  tr.addEventListener('click', () => FINAL.has(job.status) && show(job));
  job.row = tr;
  $('flight-rows').append(tr);
  updateFlightRow(job);
}

/** Redraws a job's row, and soon the counts and the map. */
export function updateFlightRow(job) {
  const tr = job.row;
  if (!tr) return;
  const done = FINAL.has(job.status);
  const r = job.report;
  tr.dataset.status = job.status;
  const reason = r ? r.reason || '' : job.error || '';
  // The cell keeps the engine's reason; its tooltip adds what failed and what to try.
  const advice = done && (job.status === 'not_localized' || job.status === 'error') ? adviceText(adviceFor(job)) : '';
  const title = [reason, advice].filter(Boolean).join('\n\n');
  tr.replaceChildren(
    el('th', { scope: 'row' }, el('button', { type: 'button', class: 'linkish', disabled: !done, title: done ? 'Show this result' : undefined, text: job.name })),
    el('td', { class: 'mono' }, capturedOf(job) ? el('time', { datetime: capturedOf(job), title: capturedOf(job).replace('T', ' '), text: capturedOf(job).slice(11) }) : null),
    el('td', {}, el('span', { class: `badge status-${job.status}`, text: STATUS_TEXT[job.status] || job.status })),
    el('td', { class: 'num mono', text: r && r.status === 'localized' && Number.isFinite(r.gps_error_m) ? fmt(r.gps_error_m, 1) : '' }),
    el('td', { class: 'reason-cell', title: title || undefined, text: reason }),
  );
  scheduleRedraw();
}

function scheduleRedraw() {
  if (timer) return;
  timer = setTimeout(() => {
    timer = null;
    redraw();
  }, REDRAW_MS);
}

/** The counts line, the card's visibility and data attributes, the track on the map. */
function redraw() {
  const card = $('flight');
  const jobs = app.jobs;
  card.hidden = jobs.length < 2;
  const recs = flightRecords();
  const fixes = fixesOf(recs);
  const pending = jobs.length - recs.length;
  const errs = recs.filter((x) => x.status === 'error').length;
  const med = median(fixes.map((x) => x.gps_error_m));
  const parts = [`${fixes.length} of ${jobs.length} localized`];
  if (med !== null) parts.push(`median error to GNSS ${fmt(med, 1)} m`);
  if (errs) parts.push(`${errs} failed`);
  if (pending) parts.push(`${pending} to go`);
  $('flight-summary').textContent = parts.join(' · ');
  card.dataset.total = String(jobs.length);
  card.dataset.final = String(recs.length);
  card.dataset.localized = String(fixes.length);
  for (const b of $('flight-actions').children) b.disabled = recs.length === 0;
  $('flight-clear').disabled = recs.length === 0;

  const gnss = ordered(recs).filter((x) => x.photo_gps).map((x) => [x.photo_gps.lat, x.photo_gps.lon]);
  if (card.hidden) drawFlight([], [], pick);
  else drawFlight(fixes, gnss, pick);
  // While a batch runs, the view widens when the track leaves it; when it ends, it fits the flight.
  const busy = jobs.some((j) => j.batch && !FINAL.has(j.status));
  const pts = fixes.map((x) => [x.lat, x.lon]).concat(gnss);
  if (busy || wasBusy) fitFlight(pts, busy);
  wasBusy = busy;
}

function pick(id) {
  const job = app.jobs.find((j) => j.id === id);
  if (job) show(job);
}

function download(key) {
  const f = FORMATS[key];
  const meta = { engine: app.engine, generated: new Date().toISOString(), photos: app.jobs.length };
  const blob = new Blob([f.write(flightRecords(), meta)], { type: f.mime });
  const url = URL.createObjectURL(blob);
  const a = el('a', { href: url, download: `skyloc-flight.${f.ext}` });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 5000);
}

/** Removes the finished photos from the table, the list of photos, the track and memory. */
function clearFinished() {
  const keep = [];
  for (const job of app.jobs) {
    if (!FINAL.has(job.status)) {
      keep.push(job);
      continue;
    }
    job.row?.remove();
    job.li?.remove();
    if (job.thumb) URL.revokeObjectURL(job.thumb);
  }
  app.jobs = keep;
  if (!$('history').childElementCount) $('history').append(el('li', { class: 'muted', text: 'None yet.' }));
  redraw();
}
