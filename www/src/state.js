// The page's state, shared by its modules. `main.js` exposes it as `window.__skyloc` (the test
// and integration hook: jobs with reports, readiness timings, respawn count, longest stall).

export const app = {
  engine: null,
  worker: null,
  workerReady: false,
  everReady: false,
  cache: {},
  tiles: new Map(),
  regions: [],
  jobs: [],
  queue: [],
  current: null,
  shown: null,
  nextId: 1,
  respawns: 0,
  readyInfo: null,
  maxStallMs: 0,
  /** The worker's WebAssembly memory, bytes, as of its last result or opened region. */
  wasmBytes: null,
  /** The last region build: {id, tiles, bytes, seconds}. */
  lastBuild: null,
  /** Helper workers of the engine: {ready, ms} (ms after the engine was ready), or null. */
  helpers: null,
  /** The last region opened by the worker: {id, open_ms, wasm_bytes}. */
  lastRegionOpen: null,
};
