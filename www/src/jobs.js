// The queued photos: each becomes a job that waits for the engine, runs with its stages shown in
// the job card, and finishes with a report, an error or a cancel; one job runs at a time. A photo's
// bytes are read only when its job starts and are handed to the worker, so a queue of hundreds
// holds only File handles. Jobs queued together (several files, a folder) form a batch: their
// stored reports are compact summaries (`compactReport`), which keeps the page's memory flat.

import { readImageInfo, readExifCaptured } from './image-info.js';
import { $, el, fmt, mib } from './dom.js';
import { app } from './state.js';
import { STAGES, addHistory, updateHistory, show } from './panel.js';
import { heightVeto } from './intake.js';
import { addFlightRow, updateFlightRow, compactReport } from './flight.js';
import { byPath } from './folder.js';

/** Files above this size are refused before they reach the worker (bytes). */
const MAX_FILE_BYTES = 64 * 1024 * 1024;
/** Photos above this many pixels get no preview (decoding them on the page costs too much memory). */
const MAX_PREVIEW_PIXELS = 50e6;

/**
 * Queues files as jobs (several at once: in name order); files over the size limit or empty are
 * refused here. `files`: File objects, or {file, path} items (a photo from a folder, named by its
 * path there).
 */
export function addFiles(files) {
  const list = [...files].map((f) => (f instanceof Blob ? { file: f, path: f.name } : f));
  const batch = list.length > 1;
  if (batch) list.sort(byPath);
  for (const { file: f, path } of list) {
    const job = { id: app.nextId++, name: path || f.name || 'pasted image', size: f.size, file: f, status: 'queued', events: {}, created: performance.now(), batch };
    app.jobs.push(job);
    addHistory(job);
    addFlightRow(job);
    if (f.size > MAX_FILE_BYTES) {
      finishJob(job, { error: `limits: the file is ${f.size} bytes (${mib(f.size)} MiB), more than the ${MAX_FILE_BYTES / 1048576} MiB the page accepts` });
      continue;
    }
    if (f.size === 0) {
      finishJob(job, { error: 'bad_input: the file is empty' });
      continue;
    }
    app.queue.push(job);
  }
  pump();
}

/** Starts the next queued job when the engine is ready and idle. */
export async function pump() {
  if (app.current || !app.workerReady || !app.queue.length) {
    if (app.queue.length && !app.workerReady) $('job-note').textContent = 'waiting for the engine…';
    return;
  }
  const job = app.queue.shift();
  app.current = job;
  job.status = 'running';
  updateHistory(job);
  updateFlightRow(job);
  startJobUi(job);
  let bytes;
  try {
    bytes = await job.file.arrayBuffer();
  } catch (e) {
    app.current = null;
    finishJob(job, { error: `bad_input: the file could not be read (${e.message})` });
    pump();
    return;
  }
  const head = new Uint8Array(bytes, 0, Math.min(bytes.byteLength, 4 << 20));
  job.info = readImageInfo(head);
  if (job.info.format === 'jpeg') job.captured = readExifCaptured(head);
  preview(job);
  if (app.current !== job) return;
  job.t0 = performance.now();
  app.worker.postMessage({ type: 'locate', job: job.id, bytes, name: job.name, heightVeto: heightVeto() }, [bytes]);
}

function startJobUi(job) {
  const fix = $('fix');
  for (const k of Object.keys(fix.dataset)) delete fix.dataset[k];
  fix.dataset.job = String(job.id);
  fix.dataset.name = job.name;
  $('job').hidden = false;
  $('job-name').textContent = `${job.name} · ${mib(job.size)} MiB`;
  $('job-note').textContent = 'running…';
  $('cancel').disabled = false;
  const ol = $('stages');
  ol.replaceChildren();
  for (const [key, label] of STAGES) {
    ol.append(
      el('li', { 'data-stage': key }, el('span', { class: 'st-label', text: label }), el('progress', { max: 1, value: 0 }), el('span', { class: 'st-time mono', text: '' })),
    );
  }
  const cv = $('preview');
  cv.getContext('2d').clearRect(0, 0, cv.width, cv.height);
}

/** Shows a stage's progress event from the worker in the job card. */
export function onProgress(job, ev) {
  job.events[ev.stage] = ev;
  const idx = STAGES.findIndex(([k]) => k === ev.stage);
  const rows = $('stages').children;
  for (let i = 0; i < rows.length; i++) {
    const li = rows[i];
    const bar = li.querySelector('progress');
    if (i < idx) {
      bar.max = 1;
      bar.value = 1;
      li.classList.add('done');
    } else if (i === idx) {
      li.classList.add('active');
      bar.max = ev.total || 1;
      bar.value = ev.done;
      const kk = ev.total > 1 ? `${ev.done}/${ev.total} · ` : '';
      li.querySelector('.st-time').textContent = `${kk}at ${fmt(ev.elapsed_ms, 0)} ms`;
      if (ev.done >= ev.total) li.classList.add('done');
    }
  }
}

async function preview(job) {
  const info = job.info;
  const cv = $('preview');
  const g = cv.getContext('2d');
  if (!info.format) {
    job.previewNote = 'not an image the page recognises';
  } else if (info.width * info.height > MAX_PREVIEW_PIXELS) {
    job.previewNote = `no preview: ${info.width} × ${info.height} px is too large to decode here`;
  } else {
    try {
      const bmp = await createImageBitmap(job.file, {
        imageOrientation: 'from-image',
        resizeWidth: 320,
        resizeQuality: 'medium',
      });
      const s = Math.min(cv.width / bmp.width, cv.height / bmp.height);
      const w = bmp.width * s;
      const h = bmp.height * s;
      if (app.current === job) {
        g.clearRect(0, 0, cv.width, cv.height);
        g.drawImage(bmp, (cv.width - w) / 2, (cv.height - h) / 2, w, h);
      }
      const thumb = new OffscreenCanvas(Math.max(1, Math.round(w / 3)), Math.max(1, Math.round(h / 3)));
      thumb.getContext('2d').drawImage(bmp, 0, 0, thumb.width, thumb.height);
      bmp.close();
      job.thumb = URL.createObjectURL(await thumb.convertToBlob({ type: 'image/jpeg', quality: 0.7 }));
      updateHistory(job);
    } catch {
      job.previewNote = 'no preview: the browser could not decode it';
    }
  }
  if (job.previewNote && app.current === job) $('job-note').textContent = `running… (${job.previewNote})`;
}

/** Ends a job with a report, an error or a cancel, and shows it. */
export function finishJob(job, { report, error, wall_ms, cancelled, helpers }) {
  job.end = performance.now();
  job.helpers = helpers ?? null;
  job.wall_ms = wall_ms ?? (job.t0 ? job.end - job.t0 : null);
  job.page_ms = job.end - job.created;
  if (cancelled) {
    job.status = 'cancelled';
    job.error = 'cancelled by you';
  } else if (error) {
    job.status = 'error';
    job.error = error;
  } else {
    job.status = report.status;
    job.report = job.batch ? compactReport(report) : report;
  }
  // A result keeps its File handle (the photo drawn at its fix and in the matches panel is
  // decoded from it while the result is shown; a file from disk holds no bytes in the page).
  if (!report) job.file = null;
  if (report && report.timings_ms && $('fix').dataset.job === String(job.id)) {
    for (const li of $('stages').children) {
      const t = report.timings_ms[li.dataset.stage];
      if (Number.isFinite(t)) {
        li.querySelector('.st-time').textContent = `${fmt(t, 0)} ms`;
        const bar = li.querySelector('progress');
        bar.value = bar.max;
        li.classList.add('done');
      }
    }
  }
  if ($('fix').dataset.job === String(job.id) || !app.current) {
    $('cancel').disabled = true;
    $('job-note').textContent = job.status === 'running' ? '' : `${job.status} after ${fmt((job.wall_ms || 0) / 1000, 2)} s`;
  }
  updateHistory(job);
  updateFlightRow(job);
  // A batch's results do not move the map; the flight's track keeps itself in view.
  show(job, { fit: !job.batch });
}
