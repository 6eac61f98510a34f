// What the page benchmarks share: the median, and the native CLI they compare against.
import { spawnSync } from 'node:child_process';
import os from 'node:os';
import path from 'node:path';

/** The median of the finite values of `xs`; null when there is none. */
export const median = (xs) => {
  const v = xs.filter(Number.isFinite).sort((a, b) => a - b);
  if (!v.length) return null;
  const m = v.length >> 1;
  return v.length % 2 ? v[m] : (v[m - 1] + v[m]) / 2;
};

/**
 * The native CLI to compare with: $SKYLOC_BIN, else the dev build (opt-level 3), built now so that
 * it is the code of this checkout.
 */
export function nativeBin(repo) {
  if (process.env.SKYLOC_BIN) return process.env.SKYLOC_BIN;
  const target = process.env.CARGO_TARGET_DIR || path.join(os.homedir(), '.cache', 'skyloc', 'target');
  const built = spawnSync('cargo', ['build', '--quiet', '--bin', 'skyloc'], {
    cwd: repo,
    env: { ...process.env, CARGO_TARGET_DIR: target },
    stdio: 'inherit',
  });
  if (built.status !== 0) throw new Error('cargo build --bin skyloc failed (or set SKYLOC_BIN)');
  return path.join(target, 'debug', 'skyloc');
}
