// Header-only inspection of a photo's bytes (no decoding): format, pixel size, whether the file
// looks complete, the EXIF GPS position and the EXIF capture time (DateTimeOriginal). The page uses it to skip previews of images too
// large to decode safely and to word its messages; the decision to reject a photo belongs to
// the WASM pipeline (which says why, with an error kind).

const PNG_SIG = [0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a];

/**
 * @param {Uint8Array} b
 * @returns {{format: 'jpeg'|'png'|null, width: number, height: number, complete: boolean, error: string|null}}
 */
export function readImageInfo(b) {
  const out = { format: null, width: 0, height: 0, complete: false, error: null };
  if (b.length >= 3 && b[0] === 0xff && b[1] === 0xd8 && b[2] === 0xff) {
    out.format = 'jpeg';
    let i = 2;
    while (i + 4 <= b.length) {
      if (b[i] !== 0xff) {
        out.error = 'the JPEG marker structure is broken';
        break;
      }
      const m = b[i + 1];
      if (m === 0xff) {
        i += 1;
        continue;
      }
      if (m === 0xd9 || m === 0xda) break;
      if (m === 0x01 || (m >= 0xd0 && m <= 0xd7)) {
        i += 2;
        continue;
      }
      const len = (b[i + 2] << 8) | b[i + 3];
      if (len < 2) {
        out.error = 'the JPEG marker structure is broken';
        break;
      }
      const isSof = m >= 0xc0 && m <= 0xcf && m !== 0xc4 && m !== 0xc8 && m !== 0xcc;
      if (isSof && i + 9 <= b.length) {
        out.height = (b[i + 5] << 8) | b[i + 6];
        out.width = (b[i + 7] << 8) | b[i + 8];
      }
      i += 2 + len;
    }
    let end = b.length;
    while (end > 2 && b[end - 1] === 0x00) end--;
    out.complete = end >= 4 && b[end - 2] === 0xff && b[end - 1] === 0xd9;
    if (!out.error && out.width === 0) out.error = 'the JPEG has no frame header (truncated or not a photo)';
    return out;
  }
  if (b.length >= 8 && PNG_SIG.every((v, k) => b[k] === v)) {
    out.format = 'png';
    if (b.length >= 24 && b[12] === 0x49 && b[13] === 0x48 && b[14] === 0x44 && b[15] === 0x52) {
      const dv = new DataView(b.buffer, b.byteOffset, b.byteLength);
      out.width = dv.getUint32(16);
      out.height = dv.getUint32(20);
    } else {
      out.error = 'the PNG has no header chunk';
    }
    const t = b.length - 8;
    out.complete = t >= 0 && b[t] === 0x49 && b[t + 1] === 0x45 && b[t + 2] === 0x4e && b[t + 3] === 0x44;
    return out;
  }
  return out;
}

/** EXIF GPS from a JPEG's APP1 segment: {lat, lon, alt_m|null} in WGS84 degrees, or null. */
export function readExifGps(b) {
  try {
    const x = exifReader(b);
    if (!x) return null;
    const { dv, u32, ifd } = x;
    const ifd0 = ifd(u32(4));
    const gpsPtr = ifd0.get(0x8825);
    if (!gpsPtr) return null;
    const gps = ifd(u32(gpsPtr.valueOff));
    const rationals = (tag) => {
      const t = gps.get(tag);
      if (!t || t.type !== 5) return null;
      const off = u32(t.valueOff);
      const v = [];
      for (let k = 0; k < t.count; k++) {
        const den = u32(off + 8 * k + 4);
        v.push(den ? u32(off + 8 * k) / den : NaN);
      }
      return v;
    };
    const ascii = (tag) => {
      const t = gps.get(tag);
      return t ? String.fromCharCode(dv.getUint8(t.valueOff)) : '';
    };
    const lat = rationals(2);
    const lon = rationals(4);
    if (!lat || !lon || lat.length < 3 || lon.length < 3) return null;
    const dms = (v) => v[0] + v[1] / 60 + v[2] / 3600;
    const la = dms(lat) * (ascii(1) === 'S' ? -1 : 1);
    const lo = dms(lon) * (ascii(3) === 'W' ? -1 : 1);
    if (!Number.isFinite(la) || !Number.isFinite(lo)) return null;
    const alt = rationals(6);
    const altRef = gps.get(5);
    const below = altRef ? dv.getUint8(altRef.valueOff) === 1 : false;
    return { lat: la, lon: lo, alt_m: alt && Number.isFinite(alt[0]) ? (below ? -alt[0] : alt[0]) : null };
  } catch {
    return null;
  }
}

/**
 * EXIF DateTimeOriginal (tag 0x9003 in the Exif IFD) of a JPEG as `YYYY-MM-DDTHH:MM:SS` — local
 * camera time, no zone, as EXIF stores it — or null when absent, blank or malformed.
 */
export function readExifCaptured(b) {
  try {
    const x = exifReader(b);
    if (!x) return null;
    const { dv, u32, ifd } = x;
    const exifPtr = ifd(u32(4)).get(0x8769);
    if (!exifPtr) return null;
    const t = ifd(u32(exifPtr.valueOff)).get(0x9003);
    if (!t || t.type !== 2 || t.count < 19) return null;
    const at = t.count > 4 ? u32(t.valueOff) : t.valueOff;
    let s = '';
    for (let k = 0; k < 19; k++) s += String.fromCharCode(dv.getUint8(at + k));
    const m = /^(\d{4}):(\d{2}):(\d{2}) (\d{2}):(\d{2}):(\d{2})$/.exec(s);
    if (!m || m[1] === '0000') return null;
    return `${m[1]}-${m[2]}-${m[3]}T${m[4]}:${m[5]}:${m[6]}`;
  } catch {
    return null;
  }
}

/**
 * A reader of a JPEG's EXIF TIFF block, or null without one: its DataView, `u16`/`u32` in its
 * byte order, and `ifd(offset)`, the tags of the IFD there ({type, count, valueOff} by tag).
 */
function exifReader(b) {
  const tiff = findExifTiff(b);
  if (!tiff) return null;
  const dv = new DataView(b.buffer, b.byteOffset + tiff.start, tiff.length);
  const le = dv.getUint16(0) === 0x4949;
  const u16 = (o) => dv.getUint16(o, le);
  const u32 = (o) => dv.getUint32(o, le);
  const ifd = (off) => {
    const tags = new Map();
    const n = u16(off);
    for (let k = 0; k < n; k++) {
      const e = off + 2 + k * 12;
      if (!tags.has(u16(e))) tags.set(u16(e), { type: u16(e + 2), count: u32(e + 4), valueOff: e + 8 });
    }
    return tags;
  };
  return { dv, u16, u32, ifd };
}

function findExifTiff(b) {
  let i = 2;
  while (i + 4 <= b.length && b[i] === 0xff) {
    const m = b[i + 1];
    if (m === 0xda || m === 0xd9) return null;
    const len = (b[i + 2] << 8) | b[i + 3];
    if (m === 0xe1 && i + 10 <= b.length && b[i + 4] === 0x45 && b[i + 5] === 0x78 && b[i + 6] === 0x69 && b[i + 7] === 0x66) {
      const start = i + 10;
      const length = Math.min(len - 8, b.length - start);
      return length > 8 ? { start, length } : null;
    }
    i += 2 + len;
  }
  return null;
}
