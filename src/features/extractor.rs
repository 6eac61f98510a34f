//! One network pass → a global descriptor and local keypoints, for a
//! reference tile (fed whole) or a query [`View`].
//!
//! The model contract (`models/README.md`): one input `image` `[1, 3, 224, 224]`
//! normalized as [`Normalization::default`]; outputs [`DENSE_OUTPUT`]
//! `[1, D, h, w]` (the stride-4 Swin-Descriptors map, raw) and
//! [`GLOBAL_OUTPUT`] `[1, G]` (NetVLAD + PCA-whitening, L2-normalized).
//! Detection and descriptors use `ReLU(dense)` (spec §2.2–§2.4, D2-Net's
//! convention).

use crate::error::{Error, Result, ResultExt};
use crate::features::inference::{
    find_output, preprocess, Network, Normalization, SWIN_INPUT_SIDE_PX,
};
use crate::features::keypoints::{detect, DenseMap, DetectParams, Keypoints};
use crate::features::views::{owning_crop, render_view, ShrunkPhoto, View};
use crate::region::bundle::ModelIdentity;
use image::RgbImage;

/// Name of the dense local-feature output.
pub const DENSE_OUTPUT: &str = "dense";

/// Name of the global-descriptor output.
pub const GLOBAL_OUTPUT: &str = "global";

/// Global descriptor and keypoints of one image.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageFeatures {
    /// L2-normalized global descriptor.
    pub global: Vec<f32>,
    /// Keypoints in the pixels of the image the caller asked about (tile
    /// image or photo), with unit descriptors.
    pub keypoints: Keypoints,
}

/// The network and its identity, ready to describe images.
#[derive(Clone, Debug)]
pub struct Extractor {
    network: Network,
    model: ModelIdentity,
    norm: Normalization,
}

impl Extractor {
    /// Loads the ONNX model (see the module docs for its contract) at
    /// 224 × 224 and checks its outputs' names and shapes.
    ///
    /// Errors: those of [`Network::from_onnx_bytes`]; [`Error::BadInput`] for
    /// a model without the two outputs of the contract.
    pub fn from_onnx_bytes(bytes: &[u8], name: &str) -> Result<Extractor> {
        let side = SWIN_INPUT_SIDE_PX;
        let network = Network::from_onnx_bytes(bytes, (side, side))?;
        // The plan's output shapes are concrete for the concrete input: the
        // dimensions are read from them, not from a probe run (one network
        // pass less at every start).
        let info = network.info();
        let output = |name: &str| {
            info.output(name).ok_or_else(|| {
                let names: Vec<&str> = info.outputs.iter().map(|o| o.name.as_str()).collect();
                Error::bad_input(
                    "network outputs",
                    format!("no output {name:?}; the model has {names:?}"),
                )
            })
        };
        let (dense, global) = (output(DENSE_OUTPUT)?, output(GLOBAL_OUTPUT)?);
        let (descriptor_dim, global_dim) = match (dense.shape.as_slice(), global.shape.as_slice()) {
            ([1, d, _, _], [1, g]) => (*d, *g),
            _ => {
                return Err(Error::bad_input(
                    "ONNX model outputs",
                    format!(
                        "dense {:?} / global {:?} are not [1, D, h, w] / [1, G]",
                        dense.shape, global.shape
                    ),
                ))
            }
        };
        let model = ModelIdentity {
            sha256: crate::region::bundle::sha256_hex(bytes),
            name: name.to_owned(),
            input_size: (side, side),
            descriptor_dim,
            global_dim,
        };
        Ok(Extractor { network, model, norm: Normalization::default() })
    }

    /// Which model this is.
    pub fn model(&self) -> &ModelIdentity {
        &self.model
    }

    /// The network input size `(W, H)`.
    pub fn input_size(&self) -> (u32, u32) {
        self.network.input_size()
    }

    /// The preprocessing normalization.
    pub fn normalization(&self) -> &Normalization {
        &self.norm
    }

    /// One network pass on a normalized input: the global descriptor and the
    /// keypoints that see texture ([`sees_texture`]), at most
    /// `max_keypoints` (0 = all), in input pixels.
    fn run(&self, input: &[f32], max_keypoints: usize) -> Result<ImageFeatures> {
        let out = self.network.run(input)?;
        let dense = find_output(&out, DENSE_OUTPUT)?;
        let global = find_output(&out, GLOBAL_OUTPUT)?.data.clone();
        let [1, c, h, w] = dense.shape.as_slice() else {
            return Err(Error::internal("dense output", format!("shape {:?}", dense.shape)));
        };
        let relu: Vec<f32> = dense.data.iter().map(|&v| v.max(0.0)).collect();
        let map = DenseMap::new(&relu, *c, *h, *w)?;
        // Every detection first: the texture gate runs before the top-N cut, so the
        // N kept are the N best textured ones (detect orders by score, ties by cell).
        let params = DetectParams { max_keypoints: 0, ..DetectParams::default() };
        let size = self.input_size();
        let all = detect(&map, &params, size, size)?;
        let mut keypoints = Keypoints { dim: all.dim, ..Keypoints::default() };
        for (i, &p) in all.positions.iter().enumerate() {
            if max_keypoints > 0 && keypoints.len() >= max_keypoints {
                break;
            }
            let (Some(d), Some(&score)) = (all.descriptor(i), all.scores.get(i)) else { continue };
            if sees_texture(input, size, &self.norm, p) {
                keypoints.positions.push(p);
                keypoints.scores.push(score);
                keypoints.descriptors.extend_from_slice(d);
            }
        }
        Ok(ImageFeatures { global, keypoints })
    }

    /// Features of a whole reference tile resized to the network input
    /// ([`preprocess`]); keypoints in the tile image's pixels, at most
    /// `max_keypoints` (0 = all).
    pub fn describe_tile(&self, tile: &RgbImage, max_keypoints: usize) -> Result<ImageFeatures> {
        let input = preprocess(tile, self.input_size(), &self.norm)?;
        let mut f = self.run(&input, max_keypoints).context("tile features")?;
        let (iw, ih) = self.input_size();
        let (tw, th) = tile.dimensions();
        for p in &mut f.keypoints.positions {
            *p = crate::features::keypoints::input_to_original(*p, (iw, ih), (tw, th));
        }
        Ok(f)
    }

    /// One network pass on `input`, a normalized `3 × H × W` tensor of the
    /// network's input size (as [`Extractor::view_input`] renders): the
    /// global descriptor and every textured keypoint, in input pixels. The
    /// unit of work the pipeline spreads over threads and helpers.
    ///
    /// # Errors
    /// [`Error::BadInput`] for an input of another length; the network's.
    pub fn pass(&self, input: &[f32]) -> Result<ImageFeatures> {
        let (w, h) = self.input_size();
        if input.len() != 3 * w as usize * h as usize {
            return Err(Error::bad_input(
                "network input",
                format!("{} values, not 3 × {w} × {h}", input.len()),
            ));
        }
        self.run(input, 0)
    }

    /// The normalized network input of `view` of `photo`.
    ///
    /// # Errors
    /// [`Error::BadInput`] when the view's input size is not the network's.
    pub fn view_input(&self, photo: &ShrunkPhoto, view: &View) -> Result<Vec<f32>> {
        if view.input_size != self.input_size() {
            return Err(Error::bad_input("view", "its input size is not the network's"));
        }
        render_view(photo, view, &self.norm)
    }

    /// Features of one view of a photo; keypoints in the photo's pixels,
    /// only those that see the photo's interior
    /// ([`View::sees_photo_interior`]), at most `max_keypoints` (0 = all).
    ///
    /// # Errors
    /// As [`Extractor::view_input`] and [`Extractor::pass`].
    pub fn describe_view(
        &self,
        photo: &ShrunkPhoto,
        view: &View,
        max_keypoints: usize,
    ) -> Result<ImageFeatures> {
        let input = self.view_input(photo, view)?;
        let f = self.pass(&input).context("query features")?;
        Ok(view_features(view, f, max_keypoints))
    }

    /// Features of a photo seen as `view` but over its whole extent: one
    /// network pass per crop of [`View::covering`] (see
    /// [`covering_features`]). A photo that fits the input gives exactly
    /// [`Extractor::describe_view`] of `view`.
    ///
    /// # Errors
    /// As [`Extractor::describe_view`].
    pub fn describe_covering(
        &self,
        photo: &ShrunkPhoto,
        view: &View,
        max_keypoints: usize,
    ) -> Result<ImageFeatures> {
        let crops = view.covering();
        if let [only] = crops.as_slice() {
            return self.describe_view(photo, only, max_keypoints);
        }
        let per_crop = crops
            .iter()
            .map(|crop| self.describe_view(photo, crop, 0))
            .collect::<Result<Vec<_>>>()?;
        covering_features(&crops, per_crop, max_keypoints)
    }
}

/// The features of one network pass `f` on `view` (input pixels, as
/// [`Extractor::pass`] gives) as features of the photo: keypoints in the
/// photo's pixels, only those that see the photo's interior
/// ([`View::sees_photo_interior`]), at most `max_keypoints` (0 = all).
pub fn view_features(view: &View, f: ImageFeatures, max_keypoints: usize) -> ImageFeatures {
    let k = &f.keypoints;
    let mut kept = Keypoints { dim: k.dim, ..Keypoints::default() };
    for (i, &p) in k.positions.iter().enumerate() {
        if max_keypoints > 0 && kept.len() >= max_keypoints {
            break;
        }
        let (Some(d), Some(&s)) = (k.descriptor(i), k.scores.get(i)) else { continue };
        if view.sees_photo_interior(p) {
            kept.positions.push(view.to_photo(p));
            kept.scores.push(s);
            kept.descriptors.extend_from_slice(d);
        }
    }
    ImageFeatures { global: f.global, keypoints: kept }
}

/// One photo's features from those of the crops of [`View::covering`]
/// (`per_crop[i]`: [`view_features`] of crop `i`, every keypoint): each
/// photo keypoint taken from the crop whose centre is nearest it
/// ([`owning_crop`]), at most `max_keypoints` per crop (0 = all), ordered by
/// score (highest first, ties in crop order). The global descriptor is the
/// L2-normalized mean of the crops'.
///
/// # Errors
/// [`Error::Internal`] when `per_crop` does not match `crops`.
pub fn covering_features(
    crops: &[View],
    per_crop: Vec<ImageFeatures>,
    max_keypoints: usize,
) -> Result<ImageFeatures> {
    if per_crop.len() != crops.len() {
        return Err(Error::internal("covering", "one set of features per crop expected"));
    }
    let mut global: Vec<f32> = Vec::new();
    // (score, crop, keypoint index in that crop's features) of each kept keypoint.
    let mut kept: Vec<(f32, usize, usize)> = Vec::new();
    for (ci, f) in per_crop.iter().enumerate() {
        if global.is_empty() {
            global = vec![0.0; f.global.len()];
        }
        for (g, x) in global.iter_mut().zip(&f.global) {
            *g += x;
        }
        let k = &f.keypoints;
        let mut taken = 0;
        for (i, &p) in k.positions.iter().enumerate() {
            if max_keypoints > 0 && taken >= max_keypoints {
                break;
            }
            let (Some(_), Some(&s)) = (k.descriptor(i), k.scores.get(i)) else { continue };
            if owning_crop(crops, p) == Some(ci) {
                kept.push((s, ci, i));
                taken += 1;
            }
        }
    }
    let norm = global.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm > 0.0 {
        global.iter_mut().for_each(|x| *x /= norm);
    }
    kept.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let dim = kept.first().and_then(|&(_, ci, _)| per_crop.get(ci)).map_or(0, |f| f.keypoints.dim);
    let mut keypoints = Keypoints { dim, ..Keypoints::default() };
    for (s, ci, i) in kept {
        let k =
            &per_crop.get(ci).ok_or_else(|| Error::internal("covering", "no such crop"))?.keypoints;
        let (Some(&p), Some(d)) = (k.positions.get(i), k.descriptor(i)) else {
            return Err(Error::internal("covering", "keypoint index out of range"));
        };
        keypoints.positions.push(p);
        keypoints.scores.push(s);
        keypoints.descriptors.extend_from_slice(d);
    }
    Ok(ImageFeatures { global, keypoints })
}

/// Half side, input pixels, of the square window around a keypoint whose
/// brightness must vary ([`sees_texture`]): 9 × 9 pixels, the input area of
/// the 2 × 2 feature cells a sub-pixel keypoint interpolates between.
pub const TEXTURE_RADIUS_PX: i64 = 4;

/// Smallest standard deviation of brightness, in 8-bit grey levels, in the
/// window around a keypoint ([`TEXTURE_RADIUS_PX`]). A uniform patch (a flat
/// grey frame, the inside of a JPEG block, an upscaled one-pixel image) has 0;
/// the network still detects "keypoints" there, from padding and window
/// boundaries, whose descriptors match any other flat patch, so they would let
/// featureless images match each other. Half a grey level is below the
/// noise of any real photo or orthophoto.
pub const MIN_KEYPOINT_TEXTURE_STD: f64 = 0.5;

/// True when the brightness (mean of R, G, B, 8-bit scale) of the
/// normalized network `input` (`3·H·W`, CHW, for `size = (W, H)`) around
/// input pixel `p` has a standard deviation of at least
/// [`MIN_KEYPOINT_TEXTURE_STD`] over the window of [`TEXTURE_RADIUS_PX`]
/// (clipped to the input). Exact arithmetic order, so every platform
/// decides alike.
pub fn sees_texture(input: &[f32], size: (u32, u32), norm: &Normalization, p: [f64; 2]) -> bool {
    let (w, h) = (i64::from(size.0), i64::from(size.1));
    let plane = (w * h) as usize;
    if input.len() < 3 * plane || !p[0].is_finite() || !p[1].is_finite() {
        return false;
    }
    let (cx, cy) = (p[0].round() as i64, p[1].round() as i64);
    let (mut n, mut sum, mut sum2) = (0.0f64, 0.0f64, 0.0f64);
    for y in (cy - TEXTURE_RADIUS_PX).max(0)..=(cy + TEXTURE_RADIUS_PX).min(h - 1) {
        for x in (cx - TEXTURE_RADIUS_PX).max(0)..=(cx + TEXTURE_RADIUS_PX).min(w - 1) {
            let at = (y * w + x) as usize;
            let grey: f64 = (0..3)
                .map(|c| f64::from(input[c * plane + at] * norm.std[c] + norm.mean[c]))
                .sum::<f64>()
                * (255.0 / 3.0);
            n += 1.0;
            sum += grey;
            sum2 += grey * grey;
        }
    }
    if n < 2.0 {
        return false;
    }
    let variance = (sum2 - sum * sum / n) / n;
    variance >= MIN_KEYPOINT_TEXTURE_STD * MIN_KEYPOINT_TEXTURE_STD
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A normalized `w × h` input whose brightness is `grey(x, y)` (8-bit levels) in every channel.
    fn input(w: u32, h: u32, grey: impl Fn(u32, u32) -> f32) -> Vec<f32> {
        let norm = Normalization::default();
        let mut v = vec![0.0f32; 3 * (w * h) as usize];
        for c in 0..3 {
            for y in 0..h {
                for x in 0..w {
                    let at = c * (w * h) as usize + (y * w + x) as usize;
                    v[at] = (grey(x, y) / 255.0 - norm.mean[c]) / norm.std[c];
                }
            }
        }
        v
    }

    #[test]
    fn a_uniform_patch_has_no_texture_at_any_grey_level() {
        let norm = Normalization::default();
        for level in [0.0, 17.0, 128.0, 255.0] {
            let v = input(32, 32, |_, _| level);
            for p in [[0.0, 0.0], [15.5, 16.0], [31.0, 31.0]] {
                assert!(!sees_texture(&v, (32, 32), &norm, p), "grey {level} at {p:?}");
            }
        }
    }

    #[test]
    fn one_grey_level_of_noise_is_texture_and_an_edge_is_seen_from_its_window() {
        let norm = Normalization::default();
        let noisy = input(32, 32, |x, y| 100.0 + ((x * 7 + y * 13) % 3) as f32);
        assert!(sees_texture(&noisy, (32, 32), &norm, [16.0, 16.0]));
        // A step at x = 16: seen within TEXTURE_RADIUS_PX of it, not beyond.
        let step = input(32, 32, |x, _| if x < 16 { 50.0 } else { 200.0 });
        assert!(sees_texture(&step, (32, 32), &norm, [12.0, 10.0]));
        assert!(!sees_texture(&step, (32, 32), &norm, [10.0, 10.0]));
        assert!(!sees_texture(&step, (32, 32), &norm, [f64::NAN, 10.0]));
    }
}
