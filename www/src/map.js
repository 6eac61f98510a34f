// The map (Leaflet, no online tiles): the bundle's own tiles as the basemap, region outlines, the
// global top-50 and reranked top-5 of a result, the fix with its 95 % uncertainty ellipse, the
// estimated footprint and the photo's own GPS; the photo itself warped onto its footprint
// (./photo-overlay.js; the shown result's only); and a flight's track: its fixes in capture-time
// order with their ellipses, and (dashed) the photos' own GNSS track.
//
// Panes: the bundle's tile images in `basemap` (z 250), the photo in `photo` (z 300), vectors in
// Leaflet's overlay pane (z 400) above both.

import L from 'leaflet';
import { ellipsePoints, offsetLatLon, distanceM, rankColour, CONFIDENCE } from './geo.js';
import { $, el, fmt } from './dom.js';
import { app } from './state.js';
import { photoOverlay } from './photo-overlay.js';
import { releasePhoto, shownPhoto } from './photo-image.js';

/** The map fits the result's features within this distance of the fix or best tile (metres). */
const FIT_RADIUS_M = 3000;

let map;
let tileLayer;
let regionLayer;
let top50Layer;
let top5Layer;
let fixLayer;
let storedLayer;
let flightLayer;
let photoLayer;
let photoTimer = null;
/** The photo overlay's opacity (0…1), kept from one result to the next. */
let photoOpacity = 0.8;
/** The photo is decoded once the result has been shown this long (ms): a batch's passing results get none. */
const PHOTO_DELAY_MS = 150;

/** Creates the map in `#map` with its layers and controls. */
export function initMap() {
  map = L.map('map', { zoomSnap: 0.25, maxZoom: 23, attributionControl: true, preferCanvas: false });
  map.attributionControl.setPrefix('Leaflet · basemap: the region bundle’s own tiles');
  map.setView([20, 0], 2);
  // For tests and integrations (window.__skyloc.map): the Leaflet map.
  app.map = map;
  // Through the CSSOM: the CSP forbids inline style attributes.
  map.createPane('basemap').style.zIndex = '250';
  map.createPane('photo').style.zIndex = '300';
  tileLayer = L.layerGroup().addTo(map);
  regionLayer = L.layerGroup().addTo(map);
  top50Layer = L.layerGroup().addTo(map);
  top5Layer = L.layerGroup().addTo(map);
  flightLayer = L.layerGroup().addTo(map);
  fixLayer = L.layerGroup().addTo(map);
  storedLayer = L.layerGroup().addTo(map);
  photoLayer = L.layerGroup().addTo(map);
  photoLayer.on('add remove', () => {
    const box = $('photo-show');
    if (box) box.checked = map.hasLayer(photoLayer);
  });
  L.control
    .layers(null, { 'Bundle tiles': tileLayer, Regions: regionLayer, 'Photo at its fix': photoLayer, 'Global top-50': top50Layer, 'Reranked top-5': top5Layer, Fix: fixLayer, Flight: flightLayer }, { collapsed: true })
    .addTo(map);
  L.control.scale({ imperial: false }).addTo(map);
}

function cornersBounds(c) {
  const lats = c.map((p) => p[0]);
  const lons = c.map((p) => p[1]);
  return L.latLngBounds([Math.min(...lats), Math.min(...lons)], [Math.max(...lats), Math.max(...lons)]);
}

/** Most tiles drawn one by one (outline, then map image); a larger set shows its regions' extents. */
export const MAX_DRAWN_TILES = 5000;

/**
 * Draws the bundle: tile outlines (replaced by their images as they arrive; up to MAX_DRAWN_TILES)
 * and regions; fits the view.
 */
export function drawBundle(tiles, regions, images) {
  tileLayer.clearLayers();
  regionLayer.clearLayers();
  for (const u of app.tileUrls || []) URL.revokeObjectURL(u);
  app.tileUrls = [];
  app.tileImageUrls = new Map();
  app.tileOutlines = new Map();
  let all = null;
  // Past MAX_DRAWN_TILES the regions' rectangles stand for their tiles: one SVG shape per tile of a
  // district-sized region (10⁵) would take the page's memory and main thread for minutes.
  const each = tiles.length <= MAX_DRAWN_TILES;
  app.tilesDrawn = each;
  for (const t of tiles) {
    const b = cornersBounds(t.corners);
    all = all ? all.extend(b) : L.latLngBounds(b.getSouthWest(), b.getNorthEast());
    if (!each) continue;
    const outline = L.polygon(t.corners, { color: '#888', weight: 1, fill: false, dashArray: '2 4', interactive: false });
    app.tileOutlines.set(t.id, outline.addTo(tileLayer));
  }
  drawTileImages(images);
  for (const r of regions) {
    L.rectangle(r.bounds, { color: '#1d6fa5', weight: 2, fill: false, dashArray: '6 6' })
      .bindTooltip(`${r.name} — ${r.tiles} tiles`)
      .addTo(regionLayer);
    all = all ? all.extend(r.bounds) : L.latLngBounds(r.bounds);
  }
  if (all && all.isValid()) {
    app.bundleBounds = all;
    map.fitBounds(all, { padding: [20, 20] });
  }
}

/** Draws the extents of the user's stored regions ({name, bounds, active}); inactive ones greyed. */
export function drawStoredRegions(list) {
  if (!storedLayer) return;
  storedLayer.clearLayers();
  for (const r of list) {
    L.rectangle(r.bounds, { color: r.active ? '#1d6fa5' : '#999', weight: 2, fill: false, dashArray: r.active ? '6 6' : '2 6', interactive: true })
      .bindTooltip(`${r.name}${r.active ? '' : ' (off)'}`)
      .addTo(storedLayer);
  }
}

/** Fits the map to `[[south, west], [north, east]]`. */
export function fitTo(bounds) {
  if (map && bounds) map.fitBounds(bounds, { padding: [20, 20] });
}

/** Replaces the outlines of the tiles in `images` ({id, mime, bytes}) by their images. */
export function drawTileImages(images) {
  for (const img of images) {
    const outline = app.tileOutlines && app.tileOutlines.get(img.id);
    const t = app.tiles && app.tiles.get(img.id);
    if (!outline || !t || !img.bytes) continue;
    const url = URL.createObjectURL(new Blob([img.bytes], { type: img.mime || t.image_mime }));
    app.tileUrls.push(url);
    app.tileImageUrls.set(img.id, url);
    tileLayer.removeLayer(outline);
    app.tileOutlines.delete(img.id);
    L.imageOverlay(url, cornersBounds(t.corners), { interactive: false, className: 'tile-img', pane: 'basemap' }).addTo(tileLayer);
  }
}

/** Draws a job's result on the map (none: clears it) and, with `fit`, fits the view to what is near the answer. */
export function drawResult(job, fit = true) {
  top50Layer.clearLayers();
  top5Layer.clearLayers();
  fixLayer.clearLayers();
  drawPhoto(job);
  const r = job && job.report;
  if (!r) return;
  // Tile ids are those of the active set the photo ran against.
  const tiles = job.tiles || app.tiles;
  const g = r.global_top50 || [];
  // The view fits what is near the answer: a bundle can span continents, and far-off
  // candidates would zoom the map out until the tiles vanish.
  const best = (r.top5 || []).find((c) => c.rank === 1) || g[0];
  const anchor =
    r.status === 'localized' && Number.isFinite(r.lat) ? [r.lat, r.lon]
    : Array.isArray(r.approximate) ? r.approximate
    : best && tiles.get(best.tile_id) ? tiles.get(best.tile_id).centre
    : r.photo_gps ? [r.photo_gps.lat, r.photo_gps.lon]
    : null;
  let bounds = null;
  const grow = (b) => {
    if (anchor && distanceM(anchor, b) > FIT_RADIUS_M) return;
    bounds = bounds ? bounds.extend(b) : L.latLngBounds(b, b);
  };
  for (const c of g) {
    const t = tiles.get(c.tile_id);
    if (!t) continue;
    L.circleMarker(t.centre, { radius: 5, color: '#222', weight: 1, fillColor: rankColour(c.rank, 50), fillOpacity: 0.9 })
      .bindTooltip(`global #${c.rank}: ${t.name} (distance ${fmt(c.distance, 3)})`)
      .addTo(top50Layer);
  }
  const top5 = r.top5 || [];
  for (const c of top5) {
    const t = tiles.get(c.tile_id);
    if (!t) continue;
    L.polygon(t.corners, { color: '#ff8c00', weight: c.rank === 1 ? 4 : 2, fill: false })
      .bindTooltip(`rerank #${c.rank} (global #${c.global_rank}): ${t.name}, ${c.inliers} inliers, score ${fmt(c.score, 3)}`)
      .addTo(top5Layer);
    L.circleMarker(t.centre, { radius: 9, color: '#ff8c00', weight: 3, fill: false }).addTo(top5Layer);
    grow(t.centre);
    if (c.rank === 1) t.corners.forEach(grow);
  }
  if (r.status === 'localized' && Number.isFinite(r.lat) && Number.isFinite(r.lon)) {
    const fix = [r.lat, r.lon];
    if (Array.isArray(r.footprint) && r.footprint.length >= 3) {
      L.polygon(r.footprint, { color: '#7b2cbf', weight: 2, fillOpacity: 0.08, className: 'footprint' }).bindTooltip('estimated photo footprint').addTo(fixLayer);
      r.footprint.forEach(grow);
    }
    const ell = ellipsePoints(r.covariance_m2, CONFIDENCE.k95);
    if (ell) {
      const poly = ell.map(([e, n]) => offsetLatLon(r.lat, r.lon, e, n));
      L.polygon(poly, { color: '#d00000', weight: 2, fillOpacity: 0.15 }).bindTooltip('95 % uncertainty ellipse').addTo(fixLayer);
      poly.forEach(grow);
    }
    L.circleMarker(fix, { radius: 6, color: '#fff', weight: 2, fillColor: '#d00000', fillOpacity: 1 })
      .bindTooltip(`fix ${fmt(r.lat, 7)}, ${fmt(r.lon, 7)}`)
      .addTo(fixLayer);
    grow(fix);
    if (r.photo_gps) {
      const gps = [r.photo_gps.lat, r.photo_gps.lon];
      const err = Number.isFinite(r.gps_error_m) ? r.gps_error_m : distanceM(fix, gps);
      L.polyline([fix, gps], { color: '#2b9348', weight: 2, dashArray: '4 4' }).addTo(fixLayer);
      L.circleMarker(gps, { radius: 6, color: '#fff', weight: 2, fillColor: '#2b9348', fillOpacity: 1 })
        .bindTooltip(`photo's own GPS — fix is ${fmt(err, 1)} m away`, { permanent: true, direction: 'right' })
        .addTo(fixLayer);
      grow(gps);
    }
  } else {
    if (Array.isArray(r.approximate) && r.approximate.length === 2) {
      L.circleMarker(r.approximate, { radius: 10, color: '#d00000', weight: 2, dashArray: '3 3', fill: false })
        .bindTooltip('coarse hint: centre of the best-supported tile (not a fix)')
        .addTo(fixLayer);
      grow(r.approximate);
    }
  }
  if (r.status !== 'localized' && r.photo_gps) {
    const gps = [r.photo_gps.lat, r.photo_gps.lon];
    L.circleMarker(gps, { radius: 6, color: '#fff', weight: 2, fillColor: '#2b9348', fillOpacity: 1 })
      .bindTooltip("photo's own GPS", { permanent: true, direction: 'right' })
      .addTo(fixLayer);
    grow(gps);
  }
  if (!bounds) {
    for (const c of g.slice(0, 10)) {
      const t = tiles.get(c.tile_id);
      if (t) grow(t.centre);
    }
  }
  if (fit && bounds && bounds.isValid()) map.fitBounds(bounds.pad(0.25), { maxZoom: 21 });
  else if (fit && app.bundleBounds) map.fitBounds(app.bundleBounds);
  showLegend(g.length > 0);
}

/** Whether a report can have its photo drawn at its fix (localized, with a four-corner footprint). */
export function hasPhotoOverlay(r) {
  return !!r && r.status === 'localized' && Array.isArray(r.footprint) && r.footprint.length === 4 && r.footprint.every((p) => Number.isFinite(p[0]) && Number.isFinite(p[1]));
}

/**
 * Draws the shown job's photo onto its footprint (or none: clears it and frees the photo). The
 * downscaled photo (./photo-image.js) is made from the job's File once the result has stayed
 * shown for PHOTO_DELAY_MS; `#fix` data-photo says where it stands: pending / shown / none.
 */
function drawPhoto(job) {
  clearTimeout(photoTimer);
  photoLayer.clearLayers();
  const fix = $('fix');
  const r = job && job.report;
  if (!hasPhotoOverlay(r) || !job.file) {
    releasePhoto();
    fix.dataset.photo = 'none';
    return;
  }
  fix.dataset.photo = 'pending';
  photoTimer = setTimeout(async () => {
    const shot = await shownPhoto(job);
    if (app.shown !== job) return;
    photoLayer.clearLayers();
    if (!shot) {
      fix.dataset.photo = 'none';
      return;
    }
    photoOverlay(shot.canvas, r.footprint, { pane: 'photo', opacity: photoOpacity, className: 'photo-overlay' }).addTo(photoLayer);
    fix.dataset.photo = 'shown';
  }, PHOTO_DELAY_MS);
}

/** The photo overlay's state: {visible, opacity (0…1)}. */
export function photoView() {
  return { visible: !!map && map.hasLayer(photoLayer), opacity: photoOpacity };
}

/** Shows or hides the photo overlay (the same switch as its entry in the layer control). */
export function setPhotoVisible(on) {
  if (on) map.addLayer(photoLayer);
  else map.removeLayer(photoLayer);
}

/** Sets the photo overlay's opacity (0…1), for this result and the next. */
export function setPhotoOpacity(o) {
  photoOpacity = Math.min(1, Math.max(0, o));
  photoLayer.eachLayer((l) => l.setOpacity(photoOpacity));
}

/**
 * Draws a flight (none: clears it): `fixes` ({id, photo, lat, lon, covariance_m2}, in track
 * order) as a line with a marker and a 95 % ellipse each, `gnss` ([lat, lon], same order) as a
 * dashed line. Clicking a marker calls `onPick(id)`.
 */
export function drawFlight(fixes, gnss, onPick) {
  flightLayer.clearLayers();
  if (gnss.length >= 2) {
    L.polyline(gnss, { color: '#2b9348', weight: 2, opacity: 0.7, dashArray: '3 6', className: 'flight-gnss', interactive: false }).addTo(flightLayer);
  }
  if (fixes.length >= 2) {
    L.polyline(fixes.map((f) => [f.lat, f.lon]), { color: '#d00000', weight: 3, opacity: 0.8, className: 'flight-track' })
      .bindTooltip('localized track, in capture-time order')
      .addTo(flightLayer);
  }
  for (const f of fixes) {
    const ell = ellipsePoints(f.covariance_m2, CONFIDENCE.k95);
    if (ell) {
      const poly = ell.map(([e, n]) => offsetLatLon(f.lat, f.lon, e, n));
      L.polygon(poly, { color: '#d00000', weight: 1, fillOpacity: 0.08, className: 'flight-ellipse', interactive: false }).addTo(flightLayer);
    }
    L.circleMarker([f.lat, f.lon], { radius: 4, color: '#fff', weight: 1.5, fillColor: '#d00000', fillOpacity: 1, className: 'flight-fix' })
      .bindTooltip(f.photo)
      .on('click', () => onPick(f.id))
      .addTo(flightLayer);
  }
}

/** Fits the view to `points` ([lat, lon]); with `grow`, only when some of them are out of view. */
export function fitFlight(points, grow = false) {
  if (!points.length) return;
  const b = L.latLngBounds(points);
  if (!b.isValid() || (grow && map.getBounds().contains(b))) return;
  map.fitBounds(b.pad(0.15), { maxZoom: 21 });
}

function showLegend(on) {
  const lg = $('legend');
  lg.hidden = !on;
  if (!on || lg.childElementCount) return;
  const bar = el('div', { class: 'legend-bar' });
  for (let k = 1; k <= 50; k += 7) bar.append(el('span', { class: 'legend-swatch', 'data-rank': k }));
  lg.append(el('div', { text: 'global rank 1 → 50' }), bar, el('div', { class: 'legend-row' }, el('span', { class: 'key key-top5' }), ' reranked top-5'), el('div', { class: 'legend-row' }, el('span', { class: 'key key-fix' }), ' fix + 95 % ellipse'), el('div', { class: 'legend-row' }, el('span', { class: 'key key-fp' }), ' footprint'), el('div', { class: 'legend-row' }, el('span', { class: 'key key-gps' }), " photo's GPS"));
  // Colours go through the CSSOM: the CSP forbids inline style attributes.
  for (const s of bar.children) s.style.background = rankColour(Number(s.dataset.rank), 50);
}
