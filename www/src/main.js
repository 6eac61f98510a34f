// The skyloc page: photo intake, the worker's life cycle, the map, the result panel and the
// flight table.
// All computation happens in ./worker.js; this thread only draws.

import 'leaflet/dist/leaflet.css';
import './style.css';
import { $ } from './dom.js';
import { app } from './state.js';
import { initMap } from './map.js';
import { MOCK, cancel, setEngine, spawnWorker } from './engine.js';
import { addFiles } from './jobs.js';
import { initIntake } from './intake.js';
import { initRegionButtons, initRegions } from './regions.js';
import { initFlight } from './flight.js';

/** Test and integration hook: the page's state, read-only by convention. */
window.__skyloc = app;

const mockMissing = MOCK && !__SKYLOC_MOCK__;
// The worker starts downloading first, before the map is set up; it reopens the stored regions
// once they are listed (below).
let regionsListed = () => {};
if (!mockMissing) spawnWorker(null, new Promise((resolve) => (regionsListed = resolve)));

initIntake(addFiles);
initMap();
initFlight();
$('cancel').addEventListener('click', cancel);

// Responsiveness probe: the longest the main thread was late for a 50 ms timer while a photo ran.
let lastTick = performance.now();
setInterval(() => {
  const now = performance.now();
  if (app.current) app.maxStallMs = Math.max(app.maxStallMs, now - lastTick - 50);
  lastTick = now;
}, 50);

if (mockMissing) setEngine('error', 'This build has no mock engine (?mock=1 needs a SKYLOC_WEB_MOCK=1 build).');
else {
  initRegionButtons();
  initRegions().finally(regionsListed);
}
