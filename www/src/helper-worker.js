// A helper worker of the locate worker (./helper-pool.js): its own WebAssembly instance and model,
// running the byte jobs of the batches it is sent (`Helper`, src/wasm/helpers.rs).
//
// Messages in:  {type:'init', module: WebAssembly.Module, model: ArrayBuffer, base}
//               {type:'batch', batch, kind, context: Uint8Array, jobs: [{index, bytes}]}
// Messages out: {type:'ready'} / {type:'init-error', message}
//               {type:'results', batch, results: [{index, bytes}]}
//               {type:'failed', batch, message, fatal}   fatal: this instance is unusable

let helper = null;

function errMessage(e) {
  return e instanceof Error ? e.message : String(e);
}

async function init({ module, model, base }) {
  const mod = await import(/* @vite-ignore */ new URL('pkg/skyloc.js', base).href);
  await mod.default({ module_or_path: module });
  if (typeof mod.Helper !== 'function') throw new Error('wasm package: no Helper export');
  helper = new mod.Helper(new Uint8Array(model));
}

function runBatch({ batch, kind, context, jobs }) {
  try {
    helper.begin(kind, batch, context);
    const results = jobs.map((j) => {
      const out = helper.run(new Uint8Array(j.bytes));
      return { index: j.index, bytes: out.buffer };
    });
    self.postMessage({ type: 'results', batch, results }, results.map((r) => r.bytes));
  } catch (e) {
    const fatal = e instanceof WebAssembly.RuntimeError || !(e instanceof Error);
    self.postMessage({ type: 'failed', batch, message: errMessage(e), fatal });
  }
}

self.onmessage = async (e) => {
  const m = e.data;
  if (m.type === 'init') {
    try {
      await init(m);
      self.postMessage({ type: 'ready' });
    } catch (err) {
      self.postMessage({ type: 'init-error', message: errMessage(err) });
    }
  } else if (m.type === 'batch') {
    if (!helper) self.postMessage({ type: 'failed', batch: m.batch, message: 'not ready', fatal: false });
    else runBatch(m);
  }
};
