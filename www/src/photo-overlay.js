// A Leaflet layer that draws an image warped onto four points of the map: the photo at its fix.
// Leaflet 1.9 has image overlays for axis-aligned bounds only; this one is a projective quad.
//
// Contract:
//   photoOverlay(source, corners, {opacity = 1, pane = 'overlayPane', className})
//   - source: an HTMLCanvasElement (or a loaded HTMLImageElement) in its own pixel frame, w × h px
//     (`width`/`height`, or `naturalWidth`/`naturalHeight`). The layer shows that element itself;
//     it creates no object URLs and never frees the source: the caller owns it.
//   - corners: four [lat, lon], the ground points of the source's TL, TR, BR, BL image corners
//     (pixels (0, 0), (w, 0), (w, h), (0, h)), e.g. a report's `footprint`.
//   - The element sits in `pane` at the layer-point origin with `transform-origin: 0 0`, its CSS
//     size its pixel size, and a CSS `matrix3d(…)` transform that is the homography
//     (./homography.js) from its pixel corners to the corners' layer points. It is recomputed on
//     zoom, viewreset, moveend and resize, and follows Leaflet's zoom animation.
//   - setOpacity(0…1) sets the element's CSS opacity; getElement() returns it; it ignores the
//     pointer (maps stay draggable through it).

import L from 'leaflet';
import { quadTransform } from './homography.js';

export const PhotoOverlay = L.Layer.extend({
  options: { opacity: 1, pane: 'overlayPane', className: '' },

  initialize(source, corners, options) {
    L.setOptions(this, options);
    this._source = source;
    this._corners = corners.map((c) => L.latLng(c));
  },

  onAdd(map) {
    const e = this._source;
    this._w = e.naturalWidth || e.width;
    this._h = e.naturalHeight || e.height;
    L.DomUtil.addClass(e, 'leaflet-photo-overlay');
    if (this.options.className) for (const c of this.options.className.split(/\s+/).filter(Boolean)) L.DomUtil.addClass(e, c);
    L.DomUtil.addClass(e, map._zoomAnimated ? 'leaflet-zoom-animated' : 'leaflet-zoom-hide');
    // Inline styles through the CSSOM (the page's CSP allows no style attributes in markup).
    Object.assign(e.style, { position: 'absolute', left: '0px', top: '0px', width: `${this._w}px`, height: `${this._h}px`, transformOrigin: '0 0', pointerEvents: 'none', opacity: String(this.options.opacity) });
    this.getPane().appendChild(e);
    this._update();
  },

  onRemove() {
    this._source.remove();
  },

  getEvents() {
    const ev = { zoom: this._update, viewreset: this._update, moveend: this._update, resize: this._update };
    if (this._map && this._map._zoomAnimated) ev.zoomanim = this._animateZoom;
    return ev;
  },

  getElement() {
    return this._source;
  },

  setOpacity(o) {
    this.options.opacity = o;
    this._source.style.opacity = String(o);
    return this;
  },

  /** The corners' layer points now (or, in a zoom animation, at its end). */
  _points(project) {
    return this._corners.map((c) => {
      const p = project(c);
      return [p.x, p.y];
    });
  },

  _apply(pts) {
    try {
      this._source.style.transform = quadTransform(this._w, this._h, pts);
      this._source.style.visibility = '';
    } catch {
      // Collapsed on screen (zoomed far out: corners on one pixel): nothing to draw.
      this._source.style.visibility = 'hidden';
    }
  },

  _update() {
    if (!this._map) return;
    // Unrounded layer points (latLngToLayerPoint rounds to whole pixels).
    const origin = this._map.getPixelOrigin();
    this._apply(this._points((c) => this._map.project(c).subtract(origin)));
  },

  _animateZoom(e) {
    // Leaflet's own overlays use this (internal) projection for the animation's end state.
    this._apply(this._points((c) => this._map._latLngToNewLayerPoint(c, e.zoom, e.center)));
  },
});

export const photoOverlay = (source, corners, options) => new PhotoOverlay(source, corners, options);
