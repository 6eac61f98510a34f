// Same ONNX model, same input, two engines, one worker each run: onnxruntime-web (wasm, 1 thread,
// its .wasm is emitted by Vite into assets/ and loaded from this origin) and tract in skyloc's WASM package, if the package
// exports `bench_model(modelBytes: Uint8Array, input: Float32Array, shape: Uint32Array, runs: number, profileRuns: number)`
// → {load_ms, run_ms: number[], outputs?: {name: Float32Array}, profile: {runs, ops: [{op, nodes, ms}]} | null}.
import * as ort from 'onnxruntime-web/wasm';

const log = (text) => self.postMessage({ type: 'log', text });
const median = (xs) => {
  const v = [...xs].sort((a, b) => a - b);
  const m = v.length >> 1;
  return v.length % 2 ? v[m] : (v[m - 1] + v[m]) / 2;
};

function seededInput(n) {
  let s = 0x9e3779b9;
  const a = new Float32Array(n);
  for (let i = 0; i < n; i++) {
    s = (Math.imul(s ^ (s >>> 15), 0x2c1b3c6d) + 0x6d2b79f5) >>> 0;
    a[i] = (s / 4294967296) * 4 - 2;
  }
  return a;
}

async function benchOrt(model, input, shape, runs) {
  ort.env.wasm.numThreads = 1;
  ort.env.wasm.simd = true;
  ort.env.wasm.proxy = false;
  const t0 = performance.now();
  const session = await ort.InferenceSession.create(model, { executionProviders: ['wasm'], graphOptimizationLevel: 'all' });
  const load_ms = performance.now() - t0;
  const feeds = { [session.inputNames[0]]: new ort.Tensor('float32', input, shape) };
  let outputs = await session.run(feeds);
  const run_ms = [];
  for (let i = 0; i < runs; i++) {
    const t = performance.now();
    outputs = await session.run(feeds);
    run_ms.push(performance.now() - t);
  }
  const o = {};
  for (const k of session.outputNames) o[k] = outputs[k].data;
  return { load_ms, run_ms, outputs: o };
}

async function benchTract(model, input, shape, runs) {
  const mod = await import(/* @vite-ignore */ new URL('pkg/skyloc.js', self.__base).href);
  await mod.default({ module_or_path: new URL('pkg/skyloc_bg.wasm', self.__base).href });
  if (typeof mod.bench_model !== 'function') return { missing: 'the WASM package does not export bench_model' };
  // `runs` timed passes, then as many again timed per operator.
  return mod.bench_model(model, input, new Uint32Array(shape), runs, runs);
}

function maxAbsDiff(a, b) {
  if (!a || !b || a.length !== b.length) return null;
  let m = 0;
  for (let i = 0; i < a.length; i++) m = Math.max(m, Math.abs(a[i] - b[i]));
  return m;
}

self.onmessage = async (e) => {
  const { base, runs, size } = e.data;
  self.__base = base;
  const result = { runs, size, engines: {} };
  try {
    const res = await fetch(new URL('models/skyloc.onnx', base));
    if (!res.ok) throw new Error(`models/skyloc.onnx: HTTP ${res.status}`);
    const model = new Uint8Array(await res.arrayBuffer());
    const shape = [1, 3, size, size];
    const input = seededInput(3 * size * size);
    log(`model ${(model.length / 1048576).toFixed(1)} MiB, input ${shape.join('×')}, ${runs} runs + 1 warm-up`);
    for (const [name, fn] of [['ort', benchOrt], ['tract', benchTract]]) {
      try {
        log(`${name}: running…`);
        const r = await fn(model, input, shape, runs);
        if (r && r.missing) {
          result.engines[name] = { missing: r.missing };
          log(`${name}: ${r.missing}`);
          continue;
        }
        const run_ms = Array.from(r.run_ms);
        result.engines[name] = { load_ms: r.load_ms, median_ms: median(run_ms), min_ms: Math.min(...run_ms), run_ms };
        result.engines[name].outputs = r.outputs;
        if (r.profile) result.engines[name].profile = r.profile;
        log(`${name}: load ${r.load_ms.toFixed(0)} ms, median ${median(run_ms).toFixed(1)} ms, min ${Math.min(...run_ms).toFixed(1)} ms`);
      } catch (err) {
        result.engines[name] = { error: String(err && err.message ? err.message : err) };
        log(`${name}: error ${result.engines[name].error}`);
      }
    }
    const o = result.engines.ort?.outputs;
    const t = result.engines.tract?.outputs;
    if (o && t) {
      result.max_abs_diff = {};
      for (const k of Object.keys(o)) result.max_abs_diff[k] = maxAbsDiff(o[k], t[k]);
      log(`max |tract − ort|: ${JSON.stringify(result.max_abs_diff)}`);
    }
    if (result.engines.ort?.median_ms && result.engines.tract?.median_ms) {
      result.ratio_tract_over_ort = result.engines.tract.median_ms / result.engines.ort.median_ms;
      log(`tract / ort = ${result.ratio_tract_over_ort.toFixed(2)}`);
    }
  } catch (err) {
    result.error = String(err && err.message ? err.message : err);
    log(`error: ${result.error}`);
  }
  for (const e2 of Object.values(result.engines)) delete e2.outputs;
  self.postMessage({ type: 'done', result });
};
