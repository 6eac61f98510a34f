//! Files in and out: bounded reads (`-` is standard input), the refusal to
//! write an output over an input, atomic writes, the model, the clock.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use skyloc::features::extractor::Extractor;
use skyloc::files::{read_bounded, read_stdin_bounded, text_of, MAX_TEXT_FILE_BYTES};
use skyloc::imagery::photo::Limits;
use skyloc::pipeline::localize::{Observer, Progress};
use skyloc::{Error, Result, ResultExt};

/// `model`, else `$SKYLOC_MODEL`, else `models/skyloc.onnx`.
pub fn model_or_default(model: Option<PathBuf>) -> PathBuf {
    model
        .or_else(|| std::env::var_os("SKYLOC_MODEL").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("models/skyloc.onnx"))
}

/// The bytes of `path` (`-`: standard input), at most `limit`; `what` names
/// the kind of file in errors ([`skyloc::files::read_bounded`]).
pub fn read_file(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    if path.as_os_str() == "-" {
        return read_stdin_bounded(limit, what);
    }
    read_bounded(path, limit, what)
}

/// The UTF-8 text of `path` (`-`: standard input), at most
/// [`MAX_TEXT_FILE_BYTES`], a leading byte-order mark dropped.
pub fn read_text(path: &Path, what: &str) -> Result<String> {
    text_of(read_file(path, MAX_TEXT_FILE_BYTES, what)?, &path.display().to_string(), what)
}

/// The bytes of the photo `path` (`-`: standard input), at most the default
/// [`Limits::max_bytes`].
pub fn read_photo(path: &Path) -> Result<Vec<u8>> {
    read_file(path, Limits::default().max_bytes, "photo")
}

/// Whether `path` names a photo a folder is expanded to: `.jpg`, `.jpeg`
/// or `.png`, in any case.
fn is_photo_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["jpg", "jpeg", "png"].iter().any(|x| e.eq_ignore_ascii_case(x)))
}

/// `paths` with each folder replaced by its photos: the files directly in
/// it (not in subfolders) named `.jpg`, `.jpeg` or `.png` in any case,
/// sorted by name. Other paths (files, `-`, paths that do not exist) are
/// kept as they are, to be read (or fail) as photos.
///
/// # Errors
/// [`Error::BadInput`] for a folder without such a photo; [`Error::Io`] for
/// a folder that cannot be listed.
pub fn expand_photo_folders(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.as_os_str() == "-" || !p.is_dir() {
            out.push(p.clone());
            continue;
        }
        let shown = p.display().to_string();
        let entries = std::fs::read_dir(p).map_err(|e| Error::io(shown.clone(), &e))?;
        let mut photos = Vec::new();
        for entry in entries {
            let path = entry.map_err(|e| Error::io(shown.clone(), &e))?.path();
            // `is_file` follows links: a link to a photo is a photo.
            if is_photo_name(&path) && path.is_file() {
                photos.push(path);
            }
        }
        if photos.is_empty() {
            return Err(Error::bad_input(
                shown,
                "the folder holds no photo (no .jpg, .jpeg or .png file; subfolders are not searched)",
            ));
        }
        photos.sort_by(|a, b| a.file_name().cmp(&b.file_name()));
        out.extend(photos);
    }
    Ok(out)
}

/// An input of a command, for [`refuse_output_onto_inputs`].
pub enum Input<'a> {
    /// A file the command reads.
    File(&'a Path),
    /// A folder whose files the command reads (not its subfolders).
    Folder(&'a Path),
}

/// `BadInput` naming `flag` when the output `out` would replace one of
/// `inputs`: the same file (after resolving links, or the same inode), or a
/// file directly inside an input folder (or the folder itself).
pub fn refuse_output_onto_inputs(flag: &str, out: &Path, inputs: &[Input]) -> Result<()> {
    let resolved = match out.canonicalize() {
        Ok(p) => Some(p),
        // Not there yet: its folder resolved, and its name.
        Err(_) => {
            let parent =
                out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            match (parent.canonicalize(), out.file_name()) {
                (Ok(dir), Some(name)) => Some(dir.join(name)),
                _ => None,
            }
        }
    };
    let refuse = |what: &str, input: &Path| {
        Err(Error::bad_input(
            flag,
            format!(
                "the output {} would replace {what} {}: write it elsewhere",
                out.display(),
                input.display()
            ),
        ))
    };
    for input in inputs {
        match *input {
            Input::File(f) => {
                let same_path =
                    matches!((&resolved, f.canonicalize()), (Some(o), Ok(i)) if *o == i);
                if same_path || same_inode(out, f) {
                    return refuse("the input", f);
                }
            }
            Input::Folder(d) => {
                if let (Some(o), Ok(dir)) = (&resolved, d.canonicalize()) {
                    if *o == dir || o.parent() == Some(dir.as_path()) {
                        return refuse("a file of the input folder", d);
                    }
                }
            }
        }
    }
    Ok(())
}

/// Whether `a` and `b` are the same file on disk (hard links included).
#[cfg(unix)]
fn same_inode(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_inode(_: &Path, _: &Path) -> bool {
    false
}

/// Writes `bytes` to `out` through a temporary file in the same folder,
/// renamed over `out` once complete: a failed or interrupted write leaves
/// any earlier `out` whole.
pub fn write_atomically(out: &Path, bytes: &[u8]) -> Result<()> {
    let shown = out.display().to_string();
    write_streaming(out, |w| w.write_all(bytes).map_err(|e| Error::io(&shown, &e)))
}

/// [`write_atomically`] of what `write` writes into the temporary file (as
/// it goes, not held in memory), synced before the rename; removed when
/// `write` fails. Returns `write`'s value.
pub fn write_streaming<T>(
    out: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<T>,
) -> Result<T> {
    let shown = out.display().to_string();
    let name = out
        .file_name()
        .ok_or_else(|| Error::bad_input(shown.clone(), "is not a file name"))?
        .to_string_lossy();
    let dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let file = std::fs::File::create(&tmp).map_err(|e| Error::io(&shown, &e))?;
    let mut w = std::io::BufWriter::new(file);
    let finished = write(&mut w).and_then(|value| {
        let file = w.into_inner().map_err(|e| Error::io(&shown, e.error()))?;
        file.sync_all().map_err(|e| Error::io(&shown, &e))?;
        std::fs::rename(&tmp, out).map_err(|e| Error::io(&shown, &e))?;
        Ok(value)
    });
    if finished.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    finished
}

/// The feature extractor of the ONNX model at `path`.
pub fn load_extractor(path: &Path) -> Result<Extractor> {
    let bytes = read_file(path, skyloc::features::inference::MAX_MODEL_BYTES, "model")?;
    let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("model");
    Extractor::from_onnx_bytes(&bytes, name).with_context(|| path.display())
}

/// Wall clock for the pipeline's timings.
pub struct WallClock(Instant);

impl WallClock {
    pub fn new() -> Self {
        WallClock(Instant::now())
    }
}

impl Observer for WallClock {
    fn now_ms(&mut self) -> f64 {
        self.0.elapsed().as_secs_f64() * 1e3
    }
    fn progress(&mut self, _p: Progress) -> Result<()> {
        Ok(())
    }
}
