// Stored regions, in the browser's Origin Private File System (OPFS): each region is a bundle
// file `regions/<id>.skyb` and its record `regions/<id>.json` ({id, name, created, bytes, tiles,
// bounds, active, origin}). The record is written last: a bundle without a record is an
// interrupted build or copy, removed when the store opens. Nothing here leaves the device.
//
// Where the window has no OPFS (some private modes), `openStore` says why and the page keeps
// regions in memory for the session only.

const DIR = 'regions';

/** A region id: time-ordered, unique on this device. */
export function newRegionId() {
  const rand = Math.floor(Math.random() * 0xffffff).toString(16).padStart(6, '0');
  return `r${Date.now().toString(36)}${rand}`;
}

/** Opens the store: `{dir}` or `{dir: null, why}` when this window cannot store files. */
export async function openStore() {
  try {
    if (!navigator.storage || !navigator.storage.getDirectory) {
      return { dir: null, why: 'this browser has no Origin Private File System' };
    }
    const root = await navigator.storage.getDirectory();
    const dir = await root.getDirectoryHandle(DIR, { create: true });
    if (navigator.storage.persist) navigator.storage.persist().catch(() => {});
    return { dir };
  } catch (e) {
    return { dir: null, why: `this window cannot store files (${e.name || 'error'}: ${e.message}; a private window?)` };
  }
}

/**
 * The stored regions: `[{record, file}]` (file: the bundle's `File`), oldest first. A bundle
 * without a record is an interrupted build or copy and is removed; a bundle whose record exists
 * but cannot be read (a write cut short by a reload) is kept with a `recovered` record, which the
 * page completes from the bundle when it opens it.
 */
export async function listRegions(dir) {
  const names = new Set();
  for await (const [name] of dir.entries()) names.add(name);
  const out = [];
  for (const name of names) {
    if (!name.endsWith('.skyb')) continue;
    const id = name.slice(0, -'.skyb'.length);
    if (!names.has(`${id}.json`)) {
      await dir.removeEntry(name).catch(() => {});
      continue;
    }
    let file;
    try {
      file = await (await dir.getFileHandle(name)).getFile();
    } catch (e) {
      console.warn(`stored region ${id}: its bundle cannot be read (${e.name}: ${e.message})`);
      continue;
    }
    let record;
    try {
      record = JSON.parse(await (await (await dir.getFileHandle(`${id}.json`)).getFile()).text());
    } catch {
      record = { id, name: `Recovered region ${id.slice(-6)}`, created: new Date(file.lastModified).toISOString(), active: true, recovered: true };
    }
    out.push({ record: { ...record, id, bytes: file.size }, file });
  }
  for (const name of names) {
    if (name.endsWith('.json') && !names.has(name.replace(/\.json$/, '.skyb'))) await dir.removeEntry(name).catch(() => {});
  }
  out.sort((a, b) => String(a.record.created).localeCompare(String(b.record.created)));
  return out;
}

/** Writes (replaces) a region's record: the step that makes its bundle a stored region. */
export async function saveRecord(dir, record) {
  const fh = await dir.getFileHandle(`${record.id}.json`, { create: true });
  const w = await fh.createWritable();
  await w.write(JSON.stringify(record));
  await w.close();
}

/** The bundle file handle of region `id` (created when absent), for the build worker. */
export async function bundleHandle(dir, id) {
  return dir.getFileHandle(`${id}.skyb`, { create: true });
}

/** The bundle `File` of region `id`. */
export async function bundleFile(dir, id) {
  return (await dir.getFileHandle(`${id}.skyb`)).getFile();
}

/** Copies a user's bundle file into the store as region `id`, reporting bytes copied. */
export async function importBundle(dir, id, file, onProgress) {
  const fh = await dir.getFileHandle(`${id}.skyb`, { create: true });
  const w = await fh.createWritable();
  try {
    const reader = file.stream().getReader();
    let done = 0;
    for (;;) {
      const { done: end, value } = await reader.read();
      if (end) break;
      await w.write(value);
      done += value.byteLength;
      if (onProgress) onProgress(done, file.size);
    }
    await w.close();
  } catch (e) {
    await w.abort().catch(() => {});
    await dir.removeEntry(`${id}.skyb`).catch(() => {});
    throw e;
  }
  return fh.getFile();
}

/** Removes region `id` (record first, so a failure half way leaves a partial bundle, not a region). */
export async function removeRegion(dir, id) {
  await dir.removeEntry(`${id}.json`).catch(() => {});
  await dir.removeEntry(`${id}.skyb`).catch(() => {});
}

/** `{usage, quota}` of this origin's storage in bytes, or null where the browser does not say. */
export async function storageEstimate() {
  try {
    const e = await navigator.storage.estimate();
    return { usage: e.usage || 0, quota: e.quota || 0 };
  } catch {
    return null;
  }
}

/** Whether `e` is the browser refusing a write for lack of storage. */
export function isQuotaError(e) {
  const text = `${(e && e.name) || ''} ${(e && e.message) || e}`;
  return /QuotaExceeded|quota/i.test(text);
}
