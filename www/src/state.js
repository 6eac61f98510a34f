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
};
