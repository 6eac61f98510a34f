//! Query views: how a photo is brought to the scale and orientation of the
//! reference tiles before it goes through the network.
//!
//! A [`View`] is a similarity from photo pixels to network-input pixels:
//! `p_net = c_net + s·R(θ)·(p_photo − c_photo)`, the point `c_photo` (the
//! photo centre, or a crop's centre) landing on the input centre. `s` (network pixels per photo pixel) comes from the scale
//! prior — the photo's ground sample distance (height ÷ focal length) over the
//! tiles' network GSD — so a metre covers the same number of network pixels in
//! the photo as in the tiles; without a prior the photo's short side fills the
//! input. `θ` turns the photo (clockwise on screen for positive θ, image y
//! pointing down): the descriptors are not rotation-invariant, so the
//! pipeline tries several rotations (a *rotation search*), or two when a DJI
//! yaw prior exists (the recorded yaw and yaw + 180°, since some DJI yaw tags
//! are wrong by 180°).
//!
//! With a [`Lens`] ([`View::with_lens`]) the view's photo coordinates are the
//! lens's *ideal* pixels: the input is sampled at the raw pixel each ray
//! lands on, so the network sees the photo dewarped and every keypoint comes
//! back in ideal pixels ([`crate::imagery::lens`] says why).
//!
//! Input pixels that fall outside the photo are black (0 before
//! normalization), as the warped crops of training are. Where the scaled
//! photo is larger than the input, a view is its centre crop, and
//! [`View::covering`] gives the crops that together show all of it.

use crate::error::{Error, Result};
use crate::features::inference::{box_average_by, normalize_to_chw, Normalization};
use crate::imagery::lens::Lens;
use image::RgbImage;

/// Photo pixels within this many network pixels of the photo's border (or
/// of the view's black padding) give no keypoints: their descriptors see the
/// padding.
pub const VIEW_BORDER_MARGIN_NET_PX: f64 = 6.0;

/// Most crops per axis of a covering ([`View::covering`]): a photo more than
/// this many inputs across at the tiles' scale is cut to its centre (the
/// scale prior of a sane flight never gets there: a Brighton photo at its
/// 50 m tiles is 1.4 inputs wide).
pub const MAX_COVERING_CROPS_PER_AXIS: u32 = 3;

/// A crop of a covering that sees the photo in fewer than this fraction of
/// its input pixels is left out (a turned photo leaves the corners of its
/// bounding box empty).
pub const MIN_CROP_PHOTO_FRACTION: f64 = 0.15;

/// Border samples per side of the photo's outline a lens-warped covering
/// bounds ([`View::covering`]).
const OUTLINE_SAMPLES_PER_SIDE: u32 = 16;

/// A similarity from photo pixels to network-input pixels (see module docs).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct View {
    /// Photo size `(W, H)` in pixels.
    pub photo_size: (u32, u32),
    /// Network input size `(w, h)` in pixels.
    pub input_size: (u32, u32),
    /// Network pixels per photo pixel, > 0.
    pub scale: f64,
    /// Rotation θ in degrees (positive turns the photo clockwise on screen).
    pub rotation_deg: f64,
    /// The photo point (pixels) that lands on the input centre: the photo
    /// centre, or another point for the crops of a covering.
    pub centre_photo: [f64; 2],
    /// The photo's lens, when its pixels are to be dewarped (module docs).
    pub lens: Option<Lens>,
}

impl View {
    /// A validated view. Errors ([`Error::BadInput`]) for empty sizes or a
    /// scale / angle that is not finite and positive.
    pub fn new(
        photo_size: (u32, u32),
        input_size: (u32, u32),
        scale: f64,
        rotation_deg: f64,
    ) -> Result<View> {
        if photo_size.0 == 0 || photo_size.1 == 0 || input_size.0 == 0 || input_size.1 == 0 {
            return Err(Error::bad_input("view", "an image size is empty"));
        }
        if !(scale.is_finite() && scale > 0.0 && rotation_deg.is_finite()) {
            return Err(Error::bad_input(
                "view",
                format!("scale {scale} / rotation {rotation_deg}° is invalid"),
            ));
        }
        let centre_photo = centre_of(photo_size);
        Ok(View { photo_size, input_size, scale, rotation_deg, centre_photo, lens: None })
    }

    /// This view seeing the photo through `lens` (module docs); `None`
    /// keeps raw pixels. Errors ([`Error::BadInput`]) when the lens's camera
    /// is not of the photo's size.
    pub fn with_lens(self, lens: Option<Lens>) -> Result<View> {
        if let Some(l) = &lens {
            if (l.camera.width, l.camera.height) != self.photo_size {
                return Err(Error::bad_input("view", "the lens is not of the photo's size"));
            }
        }
        Ok(View { lens, ..self })
    }

    /// The raw photo pixel the network pixel `q` samples: [`View::to_photo`]
    /// through the lens; `None` for a ray the lens maps nowhere.
    pub fn to_raw(&self, q: [f64; 2]) -> Option<[f64; 2]> {
        let p = self.to_photo(q);
        match &self.lens {
            Some(l) => l.distort_px(p),
            None => Some(p),
        }
    }

    fn centres(&self) -> ([f64; 2], [f64; 2]) {
        (self.centre_photo, centre_of(self.input_size))
    }

    /// Crops of this view — the same scale and rotation, other centres — whose
    /// inputs together show the whole photo: the turned, scaled photo's
    /// bounding box cut into `n × m` evenly overlapping inputs (at most
    /// [`MAX_COVERING_CROPS_PER_AXIS`] a side, crops seeing less than
    /// [`MIN_CROP_PHOTO_FRACTION`] photo left out; with a lens, the box of
    /// the photo's outline in ideal pixels, whose corners a barrel lens
    /// pushes out). A photo that fits the input gives this view alone, unchanged. The network sees the photo at
    /// the tiles' scale, so where the photo is larger than the input a single
    /// view would drop its edges (a Brighton photo at 50 m tiles: 27 % of its
    /// width).
    pub fn covering(&self) -> Vec<View> {
        let (c, s) = self.cos_sin();
        let (w, h) = (f64::from(self.photo_size.0), f64::from(self.photo_size.1));
        let (iw, ih) = (f64::from(self.input_size.0), f64::from(self.input_size.1));
        let cn = centre_of(self.input_size);
        // The box's centre offset from the input centre, and its size, input pixels.
        let (centre_offset, bw, bh) = match self.ideal_outline_box() {
            Some([x0, y0, x1, y1]) => {
                ([(x0 + x1) / 2.0 - cn[0], (y0 + y1) / 2.0 - cn[1]], x1 - x0, y1 - y0)
            }
            None => (
                [0.0, 0.0],
                self.scale * (w * c.abs() + h * s.abs()),
                self.scale * (w * s.abs() + h * c.abs()),
            ),
        };
        let count = |b: f64, i: f64| {
            let n = (b / i).ceil();
            if n.is_finite() && n > 1.0 {
                (n as u32).min(MAX_COVERING_CROPS_PER_AXIS)
            } else {
                1
            }
        };
        let (nx, ny) = (count(bw, iw), count(bh, ih));
        if nx == 1 && ny == 1 {
            return vec![*self];
        }
        // Offsets of the crop centres from the bounding box centre, input pixels: the
        // first crop starts at the box edge, the last ends at the other.
        let offsets = |n: u32, b: f64, i: f64| -> Vec<f64> {
            if n == 1 {
                return vec![0.0];
            }
            let span = (b - i).max(0.0);
            (0..n).map(|k| -span / 2.0 + span * f64::from(k) / f64::from(n - 1)).collect()
        };
        let mut crops = Vec::new();
        for &oy in &offsets(ny, bh, ih) {
            for &ox in &offsets(nx, bw, iw) {
                let centre_photo =
                    self.to_photo([cn[0] + centre_offset[0] + ox, cn[1] + centre_offset[1] + oy]);
                let crop = View { centre_photo, ..*self };
                if crop.photo_fraction() >= MIN_CROP_PHOTO_FRACTION {
                    crops.push(crop);
                }
            }
        }
        if crops.is_empty() {
            vec![*self]
        } else {
            crops
        }
    }

    /// With a lens: the input-pixel bounding box `[x0, y0, x1, y1]` of the
    /// photo's outline in ideal pixels (its border sampled every
    /// [`OUTLINE_SAMPLES_PER_SIDE`]th of a side); `None` without a lens or
    /// where the outline cannot be undistorted.
    fn ideal_outline_box(&self) -> Option<[f64; 4]> {
        let lens = self.lens.as_ref()?;
        let (w, h) = (f64::from(self.photo_size.0) - 0.5, f64::from(self.photo_size.1) - 0.5);
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        let n = OUTLINE_SAMPLES_PER_SIDE;
        for i in 0..=n {
            let t = f64::from(i) / f64::from(n);
            let (x, y) = (-0.5 + t * (w + 0.5), -0.5 + t * (h + 0.5));
            for raw in [[x, -0.5], [x, h], [-0.5, y], [w, y]] {
                let q = self.to_input(lens.undistort_px(raw)?);
                b = [b[0].min(q[0]), b[1].min(q[1]), b[2].max(q[0]), b[3].max(q[1])];
            }
        }
        Some(b)
    }

    /// Fraction of the input's pixels that see the photo, sampled on a 16 × 16 grid.
    fn photo_fraction(&self) -> f64 {
        const N: u32 = 16;
        let (w, h) = (f64::from(self.photo_size.0), f64::from(self.photo_size.1));
        let (iw, ih) = (f64::from(self.input_size.0), f64::from(self.input_size.1));
        let mut inside = 0u32;
        for j in 0..N {
            for i in 0..N {
                let q = [
                    (f64::from(i) + 0.5) * iw / f64::from(N) - 0.5,
                    (f64::from(j) + 0.5) * ih / f64::from(N) - 0.5,
                ];
                inside += u32::from(self.to_raw(q).is_some_and(|p| {
                    p[0] >= -0.5 && p[1] >= -0.5 && p[0] <= w - 0.5 && p[1] <= h - 0.5
                }));
            }
        }
        f64::from(inside) / f64::from(N * N)
    }

    fn cos_sin(&self) -> (f64, f64) {
        let t = self.rotation_deg.to_radians();
        (libm::cos(t), libm::sin(t))
    }

    /// Photo pixel → network-input pixel.
    pub fn to_input(&self, p: [f64; 2]) -> [f64; 2] {
        let (cp, cn) = self.centres();
        let (c, s) = self.cos_sin();
        let (dx, dy) = (p[0] - cp[0], p[1] - cp[1]);
        [cn[0] + self.scale * (c * dx - s * dy), cn[1] + self.scale * (s * dx + c * dy)]
    }

    /// Network-input pixel → photo pixel (inverse of [`View::to_input`]).
    pub fn to_photo(&self, q: [f64; 2]) -> [f64; 2] {
        let (cp, cn) = self.centres();
        let (c, s) = self.cos_sin();
        let (dx, dy) = ((q[0] - cn[0]) / self.scale, (q[1] - cn[1]) / self.scale);
        [cp[0] + c * dx + s * dy, cp[1] - s * dx + c * dy]
    }

    /// True when the network pixel `q` sees the photo at least
    /// [`VIEW_BORDER_MARGIN_NET_PX`] network pixels inside the photo's border
    /// (raw pixels; the margin is not dewarped).
    pub fn sees_photo_interior(&self, q: [f64; 2]) -> bool {
        let Some(p) = self.to_raw(q) else { return false };
        let m = VIEW_BORDER_MARGIN_NET_PX / self.scale;
        let (w, h) = (f64::from(self.photo_size.0), f64::from(self.photo_size.1));
        p[0] >= m - 0.5 && p[1] >= m - 0.5 && p[0] <= w - 0.5 - m && p[1] <= h - 0.5 - m
    }
}

/// The centre of an image of `(w, h)` pixels, pixel-centre convention.
fn centre_of((w, h): (u32, u32)) -> [f64; 2] {
    [(f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0]
}

/// The index of the crop whose centre is nearest the photo pixel `p` (the
/// crops of one covering share scale and rotation, so this is the nearest
/// centre in the input frame too): each photo keypoint is taken from one
/// crop only. `None` for no crops.
pub fn owning_crop(crops: &[View], p: [f64; 2]) -> Option<usize> {
    let d2 = |v: &View| (v.centre_photo[0] - p[0]).powi(2) + (v.centre_photo[1] - p[1]).powi(2);
    let mut best: Option<(usize, f64)> = None;
    for (i, v) in crops.iter().enumerate() {
        let d = d2(v);
        if best.is_none_or(|(_, b)| d < b) {
            best = Some((i, d));
        }
    }
    best.map(|(i, _)| i)
}

/// A photo box-averaged by an integer factor `k` (the largest that keeps at
/// least one averaged pixel per network pixel at a view's scale), shared by
/// every rotation of a rotation search.
#[derive(Clone, Debug)]
pub struct ShrunkPhoto {
    photo_size: (u32, u32),
    k: u32,
    width: usize,
    height: usize,
    hwc: Vec<f32>,
}

impl ShrunkPhoto {
    /// Box-averages `photo` for views of network scale `scale` (network
    /// pixels per photo pixel, > 0).
    pub fn new(photo: &RgbImage, scale: f64) -> ShrunkPhoto {
        let k = if scale.is_finite() && scale > 0.0 { (1.0 / scale).floor().max(1.0) } else { 1.0 };
        let k =
            (k.min(f64::from(u32::MAX)) as u32).clamp(1, photo.width().min(photo.height()).max(1));
        let (bw, bh) = (photo.width() / k, photo.height() / k);
        ShrunkPhoto {
            photo_size: photo.dimensions(),
            k,
            width: bw as usize,
            height: bh as usize,
            hwc: box_average_by(photo, (k, k), (bw, bh)),
        }
    }
}

/// Renders `view` of the photo as the normalized CHW network input (R, G, B
/// planes of `h·w` values): the box-averaged photo is sampled bilinearly at
/// each input pixel's preimage; outside the photo the input is black.
///
/// Errors ([`Error::BadInput`]) when the photo's size differs from the view's.
pub fn render_view(photo: &ShrunkPhoto, view: &View, norm: &Normalization) -> Result<Vec<f32>> {
    if photo.photo_size != view.photo_size {
        return Err(Error::bad_input("view", "the photo's size differs from the view's"));
    }
    let (k, bw, bh, boxed) = (photo.k, photo.width, photo.height, &photo.hwc);
    let (w, h) = (view.input_size.0 as usize, view.input_size.1 as usize);
    let mut hwc = vec![0.0f32; w * h * 3];
    for v in 0..h {
        for u in 0..w {
            let Some(p) = view.to_raw([u as f64, v as f64]) else { continue };
            let (x, y) = ((p[0] + 0.5) / f64::from(k) - 0.5, (p[1] + 0.5) / f64::from(k) - 0.5);
            if let Some(rgb) = bilinear(boxed, bw, bh, x, y) {
                hwc[(v * w + u) * 3..(v * w + u) * 3 + 3].copy_from_slice(&rgb);
            }
        }
    }
    Ok(normalize_to_chw(&hwc, w * h, norm))
}

/// Bilinear sample of an HWC image at `(x, y)`; `None` outside
/// `[-0.5, w − 0.5] × [-0.5, h − 0.5]` (edge pixels are clamped inside).
fn bilinear(img: &[f32], w: usize, h: usize, x: f64, y: f64) -> Option<[f32; 3]> {
    if w == 0 || h == 0 || !(x >= -0.5 && y >= -0.5 && x <= w as f64 - 0.5 && y <= h as f64 - 0.5) {
        return None;
    }
    let (xc, yc) = (x.clamp(0.0, (w - 1) as f64), y.clamp(0.0, (h - 1) as f64));
    let (x0, y0) = (xc.floor() as usize, yc.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((xc - x0 as f64) as f32, (yc - y0 as f64) as f32);
    let at =
        |xx: usize, yy: usize, c: usize| img.get((yy * w + xx) * 3 + c).copied().unwrap_or(0.0);
    let mut out = [0.0f32; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let top = at(x0, y0, c) * (1.0 - fx) + at(x1, y0, c) * fx;
        let bottom = at(x0, y1, c) * (1.0 - fx) + at(x1, y1, c) * fx;
        *o = top * (1.0 - fy) + bottom * fy;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn to_photo_inverts_to_input_for_any_rotation_and_scale() {
        for &(rot, s) in &[(0.0, 1.0), (90.0, 0.05), (37.5, 0.3), (-135.0, 2.0)] {
            let v = View::new((4000, 2250), (224, 224), s, rot).unwrap();
            for p in [[0.0, 0.0], [3999.0, 10.0], [1234.5, 2000.25]] {
                let q = v.to_photo(v.to_input(p));
                assert!((q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn centres_coincide_and_a_quarter_turn_is_clockwise() {
        let v = View::new((400, 200), (224, 224), 0.5, 90.0).unwrap();
        let c = v.to_input([199.5, 99.5]);
        assert!((c[0] - 111.5).abs() < 1e-12 && (c[1] - 111.5).abs() < 1e-12);
        // A point right of the photo centre goes below the input centre (clockwise with y down).
        let q = v.to_input([299.5, 99.5]);
        assert!((q[0] - 111.5).abs() < 1e-9 && (q[1] - 161.5).abs() < 1e-9, "{q:?}");
    }

    #[test]
    fn render_samples_the_right_pixels_and_pads_black() {
        let mut img = RgbImage::new(8, 4);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 30) as u8, (y * 60) as u8, 7]);
        }
        let norm = Normalization { mean: [0.0; 3], std: [1.0 / 255.0; 3] };
        let v = View::new((8, 4), (8, 8), 1.0, 0.0).unwrap();
        let chw = render_view(&ShrunkPhoto::new(&img, 1.0), &v, &norm).unwrap();
        // Row 2 of the input is photo row 0 (centres: 1.5 vs 3.5); rows 0-1 are padding.
        assert_eq!(chw[0..8], [0.0; 8]);
        assert!((chw[2 * 8 + 3] - 90.0).abs() < 1e-3);
        assert!((chw[64 + 3 * 8 + 5] - 60.0).abs() < 1e-3);
        assert!(render_view(
            &ShrunkPhoto::new(&img, 1.0),
            &View::new((9, 4), (8, 8), 1.0, 0.0).unwrap(),
            &norm
        )
        .is_err());
    }

    #[test]
    fn a_photo_that_fits_is_its_own_covering() {
        let v = View::new((4000, 2250), (224, 224), 0.038, 33.0).unwrap();
        assert_eq!(v.covering(), vec![v]);
    }

    #[test]
    fn a_covering_shows_every_photo_pixel_in_the_crop_that_owns_it() {
        // A Brighton photo at 40 m tiles (383 × 216 network pixels), straight and turned.
        for rot in [0.0, 42.9, 90.0, 180.0, 301.0] {
            let v = View::new((4000, 2250), (224, 224), 0.0959, rot).unwrap();
            let crops = v.covering();
            let n = crops.len();
            assert!((2..=4).contains(&n), "{rot}°: {n} crops");
            assert!(rot % 180.0 != 0.0 || n == 2, "{rot}°: {n} crops");
            for c in &crops {
                assert_eq!((c.scale, c.rotation_deg, c.input_size), (v.scale, rot, v.input_size));
            }
            for j in 0..=20 {
                for i in 0..=20 {
                    let p = [f64::from(i) * 3999.0 / 20.0, f64::from(j) * 2249.0 / 20.0];
                    let own = owning_crop(&crops, p).unwrap();
                    let q = crops[own].to_input(p);
                    assert!(
                        (-0.5..=223.5).contains(&q[0]) && (-0.5..=223.5).contains(&q[1]),
                        "{rot}°: photo {p:?} at {q:?} in crop {own}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_dewarped_covering_shows_every_ray_of_the_photo() {
        use crate::imagery::camera::Camera;
        use crate::imagery::lens::{Distortion, Lens};
        let cam = Camera::new(4000, 2250, 2340.0, 2340.0, 1999.5, 1124.5).unwrap();
        let d = Distortion { k1: -0.25, k2: 0.1, ..Distortion::default() };
        let lens = Lens::new(cam, d).unwrap();
        for rot in [0.0, 42.9, 90.0] {
            let v = View::new((4000, 2250), (224, 224), 0.0959, rot)
                .unwrap()
                .with_lens(Some(lens))
                .unwrap();
            let crops = v.covering();
            let plain = View::new((4000, 2250), (224, 224), 0.0959, rot).unwrap().covering();
            assert!(crops.len() >= plain.len(), "{rot}°: the barrel's corners reach farther");
            for j in 0..=20 {
                for i in 0..=20 {
                    let raw = [f64::from(i) * 3999.0 / 20.0, f64::from(j) * 2249.0 / 20.0];
                    let ideal = lens.undistort_px(raw).unwrap();
                    let own = owning_crop(&crops, ideal).unwrap();
                    let q = crops[own].to_input(ideal);
                    assert!(
                        (-0.5..=223.5).contains(&q[0]) && (-0.5..=223.5).contains(&q[1]),
                        "{rot}°: raw {raw:?} at {q:?} in crop {own}"
                    );
                    // The input pixel samples that raw pixel.
                    let back = crops[own].to_raw(q).unwrap();
                    assert!((back[0] - raw[0]).abs() < 1e-6 && (back[1] - raw[1]).abs() < 1e-6);
                }
            }
        }
        let small = Camera::new(400, 225, 234.0, 234.0, 199.5, 112.0).unwrap();
        let other = Lens::new(small, Distortion::default()).unwrap();
        let v = View::new((4000, 2250), (224, 224), 0.0959, 0.0).unwrap();
        assert!(v.with_lens(Some(other)).is_err(), "a lens of another size");
    }

    #[test]
    fn a_covering_has_at_most_three_crops_a_side() {
        let v = View::new((4000, 3000), (224, 224), 1.0, 0.0).unwrap();
        assert_eq!(v.covering().len(), 9);
        assert_eq!(owning_crop(&[], [0.0, 0.0]), None);
    }

    #[test]
    fn interior_test_uses_the_margin_in_photo_pixels() {
        let v = View::new((1000, 1000), (224, 224), 0.1, 0.0).unwrap();
        assert!(v.sees_photo_interior(v.to_input([500.0, 500.0])));
        assert!(!v.sees_photo_interior(v.to_input([30.0, 500.0])));
        assert!(v.sees_photo_interior(v.to_input([70.0, 500.0])));
    }
}
