// Small DOM and number-formatting helpers shared by the page's modules.

export const $ = (id) => document.getElementById(id);

/** An element with attributes (`class`, `text`, `on<event>` handlers, others as attributes) and children. */
export const el = (tag, attrs = {}, ...kids) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? '' : v);
  }
  for (const k of kids) if (k !== null && k !== undefined) e.append(k);
  return e;
};

/** `x` with `d` decimals, or an em dash when it is not a finite number. */
export function fmt(x, d) {
  return Number.isFinite(x) ? x.toFixed(d) : '—';
}

/** Bytes as MiB with one decimal. */
export function mib(n) {
  return (n / 1048576).toFixed(1);
}
