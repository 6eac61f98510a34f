//! Query views: how a photo is brought to the scale and orientation of the
//! reference tiles before it goes through the network.
//!
//! A [`View`] is a similarity from photo pixels to network-input pixels:
//! `p_net = c_net + s·R(θ)·(p_photo − c_photo)`, the photo centre landing on
//! the input centre. `s` (network pixels per photo pixel) comes from the scale
//! prior — the photo's ground sample distance (height ÷ focal length) over the
//! tiles' network GSD — so a metre covers the same number of network pixels in
//! the photo as in the tiles; without a prior the photo's short side fills the
//! input. `θ` turns the photo (clockwise on screen for positive θ, image y
//! pointing down): the descriptors are not rotation-invariant, so the
//! pipeline tries several rotations (a *rotation search*), or two when a DJI
//! yaw prior exists (the recorded yaw and yaw + 180°, since some DJI yaw tags
//! are wrong by 180°).
//!
//! Input pixels that fall outside the photo are black (0 before
//! normalization), as the warped crops of training are. Where the scaled
//! photo is larger than the input, the view is its centre crop.

use crate::error::{Error, Result};
use crate::inference::{box_average_by, normalize_to_chw, Normalization};
use image::RgbImage;

/// Photo pixels within this many network pixels of the photo's border (or
/// of the view's black padding) give no keypoints: their descriptors see the
/// padding.
pub const VIEW_BORDER_MARGIN_NET_PX: f64 = 6.0;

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
        Ok(View { photo_size, input_size, scale, rotation_deg })
    }

    fn centres(&self) -> ([f64; 2], [f64; 2]) {
        let c = |(w, h): (u32, u32)| [(f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0];
        (c(self.photo_size), c(self.input_size))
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
    /// [`VIEW_BORDER_MARGIN_NET_PX`] network pixels inside the photo's border.
    pub fn sees_photo_interior(&self, q: [f64; 2]) -> bool {
        let p = self.to_photo(q);
        let m = VIEW_BORDER_MARGIN_NET_PX / self.scale;
        let (w, h) = (f64::from(self.photo_size.0), f64::from(self.photo_size.1));
        p[0] >= m - 0.5 && p[1] >= m - 0.5 && p[0] <= w - 0.5 - m && p[1] <= h - 0.5 - m
    }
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
            let p = view.to_photo([u as f64, v as f64]);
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
    fn interior_test_uses_the_margin_in_photo_pixels() {
        let v = View::new((1000, 1000), (224, 224), 0.1, 0.0).unwrap();
        assert!(v.sees_photo_interior(v.to_input([500.0, 500.0])));
        assert!(!v.sees_photo_interior(v.to_input([30.0, 500.0])));
        assert!(v.sees_photo_interior(v.to_input([70.0, 500.0])));
    }
}
