// Plane homographies for the photo overlay (pure functions, no DOM; checked in Node by
// tests/e2e/run.mjs `unitChecks`).
//
// `homography(src, dst)`: the 3×3 projective map H (row-major, H[2][2] = 1) that takes each of four
// source points src[i] = [x, y] to dst[i] = [x', y']: [x'w, y'w, w]ᵀ = H · [x, y, 1]ᵀ. No three of
// the four points of either set may be collinear (then it throws). `applyHomography(H, p)` maps a
// point; `cssMatrix3d(H)` is the CSS `matrix3d(…)` that applies H to an element's local
// coordinates (with `transform-origin: 0 0`): the element's point (x, y) lands at H(x, y).

/** Solves the n×n system A·x = b in place (Gaussian elimination with partial pivoting). */
function solve(A, b) {
  const n = b.length;
  for (let c = 0; c < n; c++) {
    let p = c;
    for (let r = c + 1; r < n; r++) if (Math.abs(A[r][c]) > Math.abs(A[p][c])) p = r;
    if (!(Math.abs(A[p][c]) > 1e-300)) throw new Error('homography: degenerate points (three of them on a line?)');
    [A[c], A[p]] = [A[p], A[c]];
    [b[c], b[p]] = [b[p], b[c]];
    for (let r = c + 1; r < n; r++) {
      const f = A[r][c] / A[c][c];
      if (f === 0) continue;
      for (let k = c; k < n; k++) A[r][k] -= f * A[c][k];
      b[r] -= f * b[c];
    }
  }
  const x = new Array(n).fill(0);
  for (let r = n - 1; r >= 0; r--) {
    let s = b[r];
    for (let k = r + 1; k < n; k++) s -= A[r][k] * x[k];
    x[r] = s / A[r][r];
  }
  return x;
}

/** Applies the 3×3 homography `H` to the point `[x, y]`. */
export function applyHomography(H, [x, y]) {
  const w = H[2][0] * x + H[2][1] * y + H[2][2];
  return [(H[0][0] * x + H[0][1] * y + H[0][2]) / w, (H[1][0] * x + H[1][1] * y + H[1][2]) / w];
}

/**
 * The homography taking the four points `src` to the four points `dst` (each `[[x, y] × 4]`).
 * Both sets are first moved to their centroid and scaled to unit spread, which keeps the solve
 * well conditioned when the coordinates are large (map pixels) or far apart in size.
 */
export function homography(src, dst) {
  if (src.length !== 4 || dst.length !== 4) throw new Error('homography: four point pairs are needed');
  const norm = (pts) => {
    const cx = pts.reduce((s, p) => s + p[0], 0) / 4;
    const cy = pts.reduce((s, p) => s + p[1], 0) / 4;
    const d = pts.reduce((s, p) => s + Math.hypot(p[0] - cx, p[1] - cy), 0) / 4 || 1;
    const k = Math.SQRT2 / d;
    // T maps a point into the normalized frame; Tinv back.
    return { T: [[k, 0, -k * cx], [0, k, -k * cy], [0, 0, 1]], Tinv: [[1 / k, 0, cx], [0, 1 / k, cy], [0, 0, 1]] };
  };
  const ns = norm(src);
  const nd = norm(dst);
  const s = src.map((p) => applyHomography(ns.T, p));
  const d = dst.map((p) => applyHomography(nd.T, p));
  const A = [];
  const b = [];
  for (let i = 0; i < 4; i++) {
    const [x, y] = s[i];
    const [u, v] = d[i];
    A.push([x, y, 1, 0, 0, 0, -u * x, -u * y]);
    b.push(u);
    A.push([0, 0, 0, x, y, 1, -v * x, -v * y]);
    b.push(v);
  }
  const h = solve(A, b);
  const Hn = [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], 1]];
  const H = mul(nd.Tinv, mul(Hn, ns.T));
  const z = H[2][2];
  if (!Number.isFinite(z) || z === 0) throw new Error('homography: degenerate points');
  return H.map((row) => row.map((v) => v / z));
}

function mul(A, B) {
  return A.map((row) => [0, 1, 2].map((j) => row[0] * B[0][j] + row[1] * B[1][j] + row[2] * B[2][j]));
}

/**
 * The CSS `matrix3d(…)` of the homography `H`: column-major, with the projective row in the
 * fourth component (x' = (h00 x + h01 y + h02) / w, w = h20 x + h21 y + h22).
 */
export function cssMatrix3d(H) {
  const m = [H[0][0], H[1][0], 0, H[2][0], H[0][1], H[1][1], 0, H[2][1], 0, 0, 1, 0, H[0][2], H[1][2], 0, H[2][2]];
  return `matrix3d(${m.map((v) => (Object.is(v, -0) ? 0 : v)).join(', ')})`;
}

/** The CSS transform that maps an element of `width` × `height` px onto the four points `quad` (TL, TR, BR, BL). */
export function quadTransform(width, height, quad) {
  return cssMatrix3d(homography([[0, 0], [width, 0], [width, height], [0, height]], quad));
}
