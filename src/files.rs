//! Bounded reads of untrusted files.
//!
//! A photo, a bundle or a `map.csv` is hostile input like its bytes are: a
//! 2 GiB "photo", `/dev/zero` or a pipe must be refused at its limit, not
//! read whole first. [`read_bounded`] checks a regular file's length before
//! reading anything and reads every file through `Read::take(limit + 1)`, so
//! streams and special files stop one byte past the limit too.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// Largest text file read, bytes (16 MiB): index files (`map.csv`,
/// `map_metadata.txt`), world files, `.prj` files, JSON sidecars, query CSVs,
/// `skyloc pnp` requests, intrinsics and pose JSON. A `pnp` request at
/// [`crate::geometry::pnp::MAX_CORRESPONDENCES`] points is about 7 MB; an index of the
/// bundle's [`crate::region::bundle::BundleLimits`] 100 000 tiles at ~100 bytes a row
/// is about 10 MB.
pub const MAX_TEXT_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// The bytes of `path` (`what` names the kind of file in errors, e.g.
/// "photo"), at most `limit` of them.
///
/// A regular file longer than `limit` is refused from its length before a
/// byte is read; any other file (a pipe, `/dev/zero`) is read until one byte
/// past `limit` and then refused. Errors: [`Error::Io`] when it cannot be
/// opened or read, [`Error::LimitExceeded`] "`what` bytes" naming the path.
pub fn read_bounded(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    let shown = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| Error::io(&shown, &e))?;
    let meta = file.metadata().map_err(|e| Error::io(&shown, &e))?;
    if meta.is_file() && meta.len() > limit {
        return Err(Error::limit(format!("{shown}: {what} bytes"), limit, meta.len()));
    }
    let expected = if meta.is_file() { meta.len() } else { 0 };
    read_limited(file, limit, expected, what, &shown)
}

/// [`read_bounded`] for standard input (`what` as there).
pub fn read_stdin_bounded(limit: u64, what: &str) -> Result<Vec<u8>> {
    read_limited(std::io::stdin().lock(), limit, 0, what, "stdin")
}

/// [`read_bounded`] of text: the bytes must be UTF-8 ([`Error::BadInput`]
/// naming the offset of the first invalid byte otherwise); a leading UTF-8
/// byte-order mark is dropped.
pub fn read_text_bounded(path: &Path, limit: u64, what: &str) -> Result<String> {
    text_of(read_bounded(path, limit, what)?, &path.display().to_string(), what)
}

/// `bytes` (of the `what` shown as `shown`) as text, as [`read_text_bounded`]
/// makes it: UTF-8 required, a leading byte-order mark dropped.
pub fn text_of(bytes: Vec<u8>, shown: &str, what: &str) -> Result<String> {
    let text = String::from_utf8(bytes).map_err(|e| {
        Error::bad_input(
            shown,
            format!(
                "the {what} is not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })?;
    Ok(match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_owned(),
        None => text,
    })
}

/// Reads `r` (shown as `shown`) up to one byte past `limit`; `expected` (a
/// regular file's length, 0 when unknown) sizes the buffer, never above `limit`.
fn read_limited(
    r: impl Read,
    limit: u64,
    expected: u64,
    what: &str,
    shown: &str,
) -> Result<Vec<u8>> {
    let capacity = usize::try_from(expected.min(limit)).unwrap_or(0);
    let mut buf = Vec::with_capacity(capacity);
    r.take(limit.saturating_add(1)).read_to_end(&mut buf).map_err(|e| Error::io(shown, &e))?;
    let got = u64::try_from(buf.len()).unwrap_or(u64::MAX);
    if got > limit {
        return Err(Error::limit(
            format!("{shown}: {what} bytes (not a regular file: reading stopped past the limit)"),
            limit,
            got,
        ));
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("skyloc-files-{name}-{}", std::process::id()))
    }

    #[test]
    fn a_regular_file_over_the_limit_is_refused_from_its_length() {
        let p = temp("sparse");
        let f = std::fs::File::create(&p).unwrap();
        f.set_len(3 << 30).unwrap(); // sparse: no disk, and never read
        let e = read_bounded(&p, 1 << 20, "photo").unwrap_err();
        std::fs::remove_file(&p).ok();
        assert_eq!(e.kind(), ErrorKind::Limits, "{e}");
        assert!(e.to_string().contains(&format!("{} is more than", 3u64 << 30)), "{e}");
    }

    #[test]
    fn a_stream_stops_one_byte_past_the_limit() {
        let e = read_bounded(Path::new("/dev/zero"), 1000, "photo").unwrap_err();
        assert_eq!(
            e,
            Error::limit(
                "/dev/zero: photo bytes (not a regular file: reading stopped past the limit)",
                1000,
                1001
            )
        );
    }

    #[test]
    fn text_within_the_limit_loses_its_byte_order_mark() {
        let p = temp("bom");
        std::fs::write(&p, "\u{feff}name,lat\n").unwrap();
        let t = read_text_bounded(&p, 100, "CSV");
        let short = read_text_bounded(&p, 5, "CSV");
        std::fs::write(&p, b"ok\xff").unwrap();
        let bad = read_text_bounded(&p, 100, "CSV");
        std::fs::remove_file(&p).ok();
        assert_eq!(t.unwrap(), "name,lat\n");
        assert_eq!(short.unwrap_err().kind(), ErrorKind::Limits);
        assert!(bad.unwrap_err().to_string().contains("offset 2"));
    }
}
