// What a drop holds, as photos (or, with another `accept`, as any files: a region's imagery):
// plain files as they are, and the JPEG/PNG files inside dropped folders (recursively; via DataTransferItem.webkitGetAsEntry, which Chromium, Firefox and Safari
// have). No DOM globals: the end-to-end test runs `walkEntries` in Node on fake entries.
//
// Items are {file: File, path: string}: `path` is the name relative to the dropped folder's parent
// ("flight/DJI_0018.JPG"), or the file's name for a plain file.

/**
 * Whether a path is hidden: a file or folder whose name starts with a dot (".DS_Store", macOS
 * "._DJI_0018.JPG" companions, ".thumbnails/"). Those are left out without a word.
 */
export function isHidden(path) {
  return path.split('/').some((part) => part.startsWith('.'));
}

/** Whether a file in a folder is taken as a photo: a JPEG or PNG by extension or type, not hidden. */
export function isPhoto(path, type = '') {
  if (isHidden(path)) return false;
  return /\.(jpe?g|png)$/i.test(path.split('/').pop()) || /^image\/(jpeg|png)$/i.test(type);
}

/** Items in path order (code-unit order, as the exports sort names). */
export function byPath(a, b) {
  return a.path < b.path ? -1 : a.path > b.path ? 1 : 0;
}

const readBatch = (reader) => new Promise((resolve, reject) => reader.readEntries(resolve, reject));
const fileOf = (entry) => new Promise((resolve, reject) => entry.file(resolve, reject));

/**
 * Walks FileSystemEntry objects (files and directories, recursively). Returns
 * {items, skipped}: the photos as items in path order, and how many other files were left out.
 */
export async function walkEntries(entries, accept = isPhoto) {
  const items = [];
  let skipped = 0;
  const visit = async (entry) => {
    if (entry.isDirectory) {
      if (entry.name.startsWith('.')) return;
      const reader = entry.createReader();
      // readEntries answers in batches (Chromium: 100 at a time) until an empty one.
      for (let batch = await readBatch(reader); batch.length; batch = await readBatch(reader)) {
        for (const e of batch) await visit(e);
      }
    } else if (entry.isFile) {
      const path = (entry.fullPath || entry.name).replace(/^\/+/, '');
      if (isHidden(path)) return;
      if (!accept(path)) {
        skipped++;
        return;
      }
      try {
        items.push({ file: await fileOf(entry), path });
      } catch {
        skipped++;
      }
    }
  };
  for (const e of entries) await visit(e);
  items.sort(byPath);
  return { items, skipped };
}

/**
 * A drop's photos. Must be called during the drop event (the browser clears the DataTransfer
 * after it): it takes the entries and files synchronously and walks folders afterwards.
 * Returns {items, skipped, folders} (folders: how many folders were dropped) at once when the
 * drop holds no folder — so plain files are queued within the drop event, as before — and a
 * promise of it otherwise.
 */
export function dropItems(dt, accept = isPhoto) {
  const list = [...(dt.items || [])].filter((it) => it.kind === 'file');
  const entries = list.map((it) => (typeof it.webkitGetAsEntry === 'function' ? it.webkitGetAsEntry() : null));
  const dirs = entries.filter((e) => e && e.isDirectory);
  if (!dirs.length) {
    const files = [...(dt.files || [])];
    return { items: files.map((f) => ({ file: f, path: f.name })), skipped: 0, folders: 0 };
  }
  const plain = list.map((it, k) => (entries[k] && entries[k].isDirectory ? null : it.getAsFile())).filter(Boolean);
  return walkEntries(dirs, accept).then(({ items, skipped }) => ({
    items: [...plain.map((f) => ({ file: f, path: f.name })), ...items],
    skipped,
    folders: dirs.length,
  }));
}

/** The photos of a folder chosen with `<input webkitdirectory>` (files carry webkitRelativePath). */
export function folderInputItems(files, accept = isPhoto) {
  const items = [];
  let skipped = 0;
  for (const f of files) {
    const path = f.webkitRelativePath || f.name;
    if (accept(path, f.type)) items.push({ file: f, path });
    else if (!isHidden(path)) skipped++;
  }
  items.sort(byPath);
  return { items, skipped };
}
