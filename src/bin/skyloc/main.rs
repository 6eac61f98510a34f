//! `skyloc` — the native command-line tool.
//!
//! Subcommands:
//!
//! * `skyloc bundle DIR... --out B` — cut georeferenced imagery into tiles and
//!   precompute their features into one region bundle.
//! * `skyloc locate PHOTO... --bundle B` — where was the drone?
//! * `skyloc match A B` — keypoints, matches, RANSAC inliers, transform A → B.
//! * `skyloc eval --bundle B --queries CSV` — recall@N and position errors.
//! * `skyloc photo PHOTO...` — what skyloc reads from a photo: size, EXIF GNSS,
//!   DJI XMP attitude and altitude, and the camera intrinsics it would use.
//! * `skyloc region DIR` — the georeferenced tiles of a folder, their
//!   footprints and ground sample distance; with `--photos`, where each
//!   photo's own GNSS fix falls on them.
//! * `skyloc pnp FILE` — pooled planar PnP on 2-D ↔ lat/lon correspondences
//!   given as JSON (see `PnpRequest`), printing the position fix.
//!
//! Every subcommand takes `--json` for one machine-readable object on stdout.
//! Exit status: 0 on success, 1 on bad input, 2 on usage errors, 3 internal.

#[cfg(not(target_arch = "wasm32"))]
mod cli;
#[cfg(not(target_arch = "wasm32"))]
mod pipeline_cmds;

#[cfg(not(target_arch = "wasm32"))]
fn main() -> std::process::ExitCode {
    cli::main()
}

/// The CLI is native only; on wasm32 this binary is an empty shell so that
/// `cargo build --target wasm32-unknown-unknown --tests` still succeeds.
#[cfg(target_arch = "wasm32")]
fn main() {}
