// The shown result's photo, downscaled onto a canvas (at most 1024 px on its long side), for the
// photo overlay on the map and the matches panel. Decoded from the job's File with
// `createImageBitmap(file, {imageOrientation: 'from-image'})`: the upright photo, the pixel frame
// of the report (EXIF orientation applied). One photo is held at a time: asking for another job's
// frees the previous canvas, so a batch of hundreds keeps one.

/** Long side of the downscaled photo (px). */
export const PHOTO_MAX_SIDE = 1024;
/** Photos above this many pixels are not decoded on the page (as for the preview). */
const MAX_DECODE_PIXELS = 50e6;

let held = null;

/**
 * The job's photo: a promise of {canvas, width, height} (`width` × `height`: the upright photo's
 * full size, the report's pixel frame), or of null when the page has no file to decode or cannot.
 */
export function shownPhoto(job) {
  if (held && held.job === job) return held.promise;
  releasePhoto();
  const promise = decode(job).catch(() => null);
  held = { job, promise };
  return promise;
}

/** Frees the held photo. */
export function releasePhoto() {
  if (!held) return;
  held.promise.then((p) => {
    if (p) {
      p.canvas.width = 0;
      p.canvas.height = 0;
    }
  });
  held = null;
}

async function decode(job) {
  if (!job.file) return null;
  if (job.info && job.info.width * job.info.height > MAX_DECODE_PIXELS) return null;
  const bmp = await createImageBitmap(job.file, { imageOrientation: 'from-image' });
  try {
    const s = Math.min(1, PHOTO_MAX_SIDE / Math.max(bmp.width, bmp.height));
    const canvas = document.createElement('canvas');
    canvas.width = Math.max(1, Math.round(bmp.width * s));
    canvas.height = Math.max(1, Math.round(bmp.height * s));
    const g = canvas.getContext('2d');
    g.imageSmoothingQuality = 'high';
    g.drawImage(bmp, 0, 0, canvas.width, canvas.height);
    return { canvas, width: bmp.width, height: bmp.height };
  } finally {
    bmp.close();
  }
}
