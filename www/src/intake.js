// Photo intake: the drop zone (also a button that opens the file picker), a drop anywhere on the
// page (files or whole folders: their JPEG/PNG photos, recursively), a folder picker, paste; and
// the take-off switch that turns the height veto off for the photos run after it. `#intake-note`
// says what a folder gave.

import { $ } from './dom.js';
import { dropItems, folderInputItems, isHidden, isPhoto } from './folder.js';
import { isRegionDrop, openRegionItems } from './regions.js';

// The take-off switch is remembered on this device (localStorage, never sent anywhere), so a
// field session flown from a hill keeps it across reloads; the box shows its state. Where storage
// is unavailable (blocked, some private modes) the switch starts off and is not remembered.
const OFF_GROUND_KEY = 'skyloc.offGround';
let offGround;

/** Whether the height veto applies to the photo that starts now (the take-off switch is off). */
export function heightVeto() {
  return !offGround.checked;
}

/** Wires the take-off switch and every way in for files; `addFiles(files)` receives them. */
export function initIntake(addFiles) {
  offGround = $('off-ground');
  try {
    offGround.checked = localStorage.getItem(OFF_GROUND_KEY) === '1';
  } catch {
    /* storage unavailable */
  }
  offGround.addEventListener('change', () => {
    try {
      localStorage.setItem(OFF_GROUND_KEY, offGround.checked ? '1' : '0');
    } catch {
      /* storage unavailable */
    }
  });
  const drop = $('drop');
  const input = $('file');
  const folder = $('folder');
  drop.addEventListener('click', () => input.click());
  drop.addEventListener('keydown', (e) => {
    if (e.key === 'Enter' || e.key === ' ') {
      e.preventDefault();
      input.click();
    }
  });
  input.addEventListener('change', () => {
    addFiles([...input.files]);
    input.value = '';
  });
  $('folder-button').addEventListener('click', () => folder.click());
  folder.addEventListener('change', () => {
    const { items, skipped } = folderInputItems([...folder.files]);
    folder.value = '';
    noteFolder(items.length, skipped, 1);
    if (items.length) addFiles(items);
  });
  for (const ev of ['dragenter', 'dragover']) {
    drop.addEventListener(ev, (e) => {
      e.preventDefault();
      drop.classList.add('over');
    });
  }
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  const onDrop = (e) => {
    e.preventDefault();
    if (!e.dataTransfer) return;
    // A bundle, a GeoTIFF or a georeference file makes the whole drop a region (Regions panel).
    const take = ({ items, skipped, folders }) => {
      if (isRegionDrop(items.map((i) => i.path))) {
        openRegionItems(items.filter((i) => !isHidden(i.path)));
        return;
      }
      const photos = items.filter((i) => !folders || isPhoto(i.path, i.file.type));
      const left = skipped + items.length - photos.length;
      if (folders) noteFolder(photos.length, left, folders);
      if (photos.length) addFiles(photos);
    };
    const got = dropItems(e.dataTransfer, (p) => !isHidden(p));
    if (got instanceof Promise) got.then(take);
    else take(got);
  };
  drop.addEventListener('drop', (e) => {
    e.stopPropagation();
    drop.classList.remove('over');
    onDrop(e);
  });
  // A photo dropped anywhere else must not make the browser navigate away.
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', onDrop);
  window.addEventListener('paste', (e) => {
    const files = [...(e.clipboardData?.files || [])];
    if (files.length) addFiles(files);
  });
}

function noteFolder(n, skipped, folders) {
  const from = folders === 1 ? 'the folder' : `${folders} folders`;
  const left = skipped ? `; left out ${skipped} file${skipped === 1 ? '' : 's'} that ${skipped === 1 ? 'is' : 'are'} not JPEG or PNG` : '';
  const note = $('intake-note');
  note.textContent = `${n} photo${n === 1 ? '' : 's'} from ${from}${left}.`;
  note.hidden = false;
}
