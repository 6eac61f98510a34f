//! Local and global features: the network, keypoints, matching and the
//! adaptive distance filter.
//!
//! * [`inference`]: ONNX models run by tract (one optimized plan per input size)
//!   and their exact preprocessing.
//! * [`views`]: the photo brought to the tiles' scale and a trial rotation, and
//!   the crops that cover it (the network's input).
//! * [`keypoints`]: hard detection, sub-pixel refinement and descriptors on a
//!   dense feature map; the soft detection score.
//! * [`extractor`]: one network pass → global descriptor + keypoints of a tile or
//!   a query view.
//! * [`matching`]: exact mutual nearest neighbours of L2-normalized descriptors.
//! * [`adf`]: the adaptive distance filter (paper, legacy, off).

pub mod adf;
pub mod extractor;
pub mod inference;
pub mod keypoints;
pub mod matching;
pub mod views;
