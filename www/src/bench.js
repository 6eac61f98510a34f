// Drives src/bench-worker.js and shows its numbers; `#bench-result[data-json]` is the hook the
// benchmark runner (tests/e2e/run.mjs --bench-ort N) reads.
import './style.css';

const params = new URLSearchParams(location.search);
const runs = Math.max(1, Number(params.get('runs') || 10));
const size = Math.max(32, Number(params.get('size') || 224));
const out = document.getElementById('out');
const state = document.getElementById('state');
const btn = document.getElementById('run');

function run() {
  btn.disabled = true;
  out.textContent = '';
  const res = document.getElementById('bench-result');
  delete res.dataset.json;
  const w = new Worker(new URL('./bench-worker.js', import.meta.url), { type: 'module', name: 'skyloc-bench' });
  w.onmessage = (e) => {
    const m = e.data;
    if (m.type === 'log') {
      out.textContent += m.text + '\n';
      state.textContent = m.text;
    } else if (m.type === 'done') {
      res.dataset.json = JSON.stringify(m.result);
      state.textContent = 'done';
      btn.disabled = false;
      w.terminate();
    }
  };
  w.onerror = (e) => {
    res.dataset.json = JSON.stringify({ error: e.message || 'worker error' });
    state.textContent = `error: ${e.message}`;
    btn.disabled = false;
  };
  w.postMessage({ base: new URL('.', location.href).href, runs, size });
}

btn.addEventListener('click', run);
if (params.get('auto') === '1') run();
