// Photo intake: the drop zone (also a button that opens the file picker), a drop anywhere on the
// page, paste; and the take-off switch that turns the height veto off for the photos run after it.

import { $ } from './dom.js';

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
  for (const ev of ['dragenter', 'dragover']) {
    drop.addEventListener(ev, (e) => {
      e.preventDefault();
      drop.classList.add('over');
    });
  }
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (e) => {
    e.preventDefault();
    e.stopPropagation();
    drop.classList.remove('over');
    if (e.dataTransfer && e.dataTransfer.files.length) addFiles([...e.dataTransfer.files]);
  });
  // A photo dropped anywhere else must not make the browser navigate away.
  window.addEventListener('dragover', (e) => e.preventDefault());
  window.addEventListener('drop', (e) => {
    e.preventDefault();
    if (e.dataTransfer && e.dataTransfer.files.length) addFiles([...e.dataTransfer.files]);
  });
  window.addEventListener('paste', (e) => {
    const files = [...(e.clipboardData?.files || [])];
    if (files.length) addFiles(files);
  });
}
