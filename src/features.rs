//! One network pass → a global descriptor and local keypoints, for a
//! reference tile (fed whole) or a query [`View`].
//!
//! The model contract (`models/README.md`): one input `image` `[1, 3, 224, 224]`
//! normalized as [`Normalization::default`]; outputs [`DENSE_OUTPUT`]
//! `[1, D, h, w]` (the stride-4 Swin-Descriptors map, raw) and
//! [`GLOBAL_OUTPUT`] `[1, G]` (NetVLAD + PCA-whitening, L2-normalized).
//! Detection and descriptors use `ReLU(dense)` (spec §2.2–§2.4, D2-Net's
//! convention).

use crate::bundle::ModelIdentity;
use crate::error::{Error, Result, ResultExt};
use crate::inference::{find_output, preprocess, Network, Normalization, SWIN_INPUT_SIDE_PX};
use crate::keypoints::{detect, DenseMap, DetectParams, Keypoints};
use crate::views::{owning_crop, render_view, ShrunkPhoto, View};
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
    /// 224 × 224 and checks its outputs by one run on a black image.
    ///
    /// Errors: those of [`Network::from_onnx_bytes`]; [`Error::BadInput`] for
    /// a model without the two outputs of the contract.
    pub fn from_onnx_bytes(bytes: &[u8], name: &str) -> Result<Extractor> {
        let side = SWIN_INPUT_SIDE_PX;
        let network = Network::from_onnx_bytes(bytes, (side, side))?;
        let probe = network.run(&vec![0.0; 3 * side as usize * side as usize])?;
        let dense = find_output(&probe, DENSE_OUTPUT)?;
        let global = find_output(&probe, GLOBAL_OUTPUT)?;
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
            sha256: crate::bundle::sha256_hex(bytes),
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

    fn run(&self, input: &[f32], max_keypoints: usize) -> Result<ImageFeatures> {
        let out = self.network.run(input)?;
        let dense = find_output(&out, DENSE_OUTPUT)?;
        let global = find_output(&out, GLOBAL_OUTPUT)?.data.clone();
        let [1, c, h, w] = dense.shape.as_slice() else {
            return Err(Error::internal("dense output", format!("shape {:?}", dense.shape)));
        };
        let relu: Vec<f32> = dense.data.iter().map(|&v| v.max(0.0)).collect();
        let map = DenseMap::new(&relu, *c, *h, *w)?;
        let params = DetectParams { max_keypoints, ..DetectParams::default() };
        let size = self.input_size();
        let keypoints = detect(&map, &params, size, size)?;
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
            *p = crate::keypoints::input_to_original(*p, (iw, ih), (tw, th));
        }
        Ok(f)
    }

    /// Features of one view of a photo; keypoints in the photo's pixels,
    /// only those that see the photo's interior
    /// ([`View::sees_photo_interior`]), at most `max_keypoints` (0 = all).
    pub fn describe_view(
        &self,
        photo: &ShrunkPhoto,
        view: &View,
        max_keypoints: usize,
    ) -> Result<ImageFeatures> {
        if view.input_size != self.input_size() {
            return Err(Error::bad_input("view", "its input size is not the network's"));
        }
        let input = render_view(photo, view, &self.norm)?;
        let f = self.run(&input, 0).context("query features")?;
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
        Ok(ImageFeatures { global: f.global, keypoints: kept })
    }

    /// Features of a photo seen as `view` but over its whole extent: one
    /// network pass per crop of [`View::covering`], each photo keypoint taken
    /// from the crop whose centre is nearest it ([`owning_crop`]), at most
    /// `max_keypoints` per crop (0 = all), ordered by score (highest first,
    /// ties in crop order). The global descriptor is the L2-normalized mean of
    /// the crops'. A photo that fits the input gives exactly
    /// [`Extractor::describe_view`] of `view`.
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
        let mut global: Vec<f32> = Vec::new();
        let mut per_crop: Vec<Keypoints> = Vec::with_capacity(crops.len());
        // (score, crop, keypoint index in that crop's features) of each kept keypoint.
        let mut kept: Vec<(f32, usize, usize)> = Vec::new();
        for (ci, crop) in crops.iter().enumerate() {
            let f = self.describe_view(photo, crop, 0)?;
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
                if owning_crop(&crops, p) == Some(ci) {
                    kept.push((s, ci, i));
                    taken += 1;
                }
            }
            per_crop.push(f.keypoints);
        }
        let norm = global.iter().map(|x| x * x).sum::<f32>().sqrt();
        if norm > 0.0 {
            global.iter_mut().for_each(|x| *x /= norm);
        }
        kept.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let dim = kept.first().and_then(|&(_, ci, _)| per_crop.get(ci)).map_or(0, |k| k.dim);
        let mut keypoints = Keypoints { dim, ..Keypoints::default() };
        for (s, ci, i) in kept {
            let k = per_crop.get(ci).ok_or_else(|| Error::internal("covering", "no such crop"))?;
            let (Some(&p), Some(d)) = (k.positions.get(i), k.descriptor(i)) else {
                return Err(Error::internal("covering", "keypoint index out of range"));
            };
            keypoints.positions.push(p);
            keypoints.scores.push(s);
            keypoints.descriptors.extend_from_slice(d);
        }
        Ok(ImageFeatures { global, keypoints })
    }
}
