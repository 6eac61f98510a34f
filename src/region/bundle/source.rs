//! Where an opened bundle's bytes come from: [`ByteSource`], positioned reads
//! of a byte range.
//!
//! A source is read at arbitrary offsets from any thread with no seek state,
//! so one opened [`Bundle`](super::Bundle) can serve several readers. The
//! trait is object-safe and synchronous: a browser source (a `Blob` read with
//! `FileReaderSync`, an OPFS sync access handle, HTTP `Range` requests from a
//! Web Worker) implements it the same way as a file.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Random-access bytes of a known length.
pub trait ByteSource: Send + Sync {
    /// Length in bytes.
    fn len(&self) -> u64;

    /// Fills `buf` with the bytes at `offset..offset + buf.len()`.
    ///
    /// Errors: [`Error::BadInput`] for a range past [`ByteSource::len`],
    /// [`Error::Io`] when the bytes cannot be read.
    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()>;

    /// Whether [`ByteSource::len`] is 0.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The error for a read of `want` bytes at `offset` from a `len`-byte source.
pub(crate) fn past_end(offset: u64, want: usize, len: u64) -> Error {
    Error::bad_input(
        format!("bytes {offset}..{}", u128::from(offset) + want as u128),
        format!("lie past the end of the {len}-byte file: it is truncated"),
    )
}

impl ByteSource for [u8] {
    fn len(&self) -> u64 {
        <[u8]>::len(self) as u64
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        let src = usize::try_from(offset)
            .ok()
            .and_then(|a| Some((a, a.checked_add(buf.len())?)))
            .and_then(|(a, b)| self.get(a..b))
            .ok_or_else(|| past_end(offset, buf.len(), self.len() as u64))?;
        buf.copy_from_slice(src);
        Ok(())
    }
}

impl ByteSource for Vec<u8> {
    fn len(&self) -> u64 {
        self.as_slice().len() as u64
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        self.as_slice().read_at(offset, buf)
    }
}

impl<S: ByteSource + ?Sized> ByteSource for Arc<S> {
    fn len(&self) -> u64 {
        (**self).len()
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        (**self).read_at(offset, buf)
    }
}

impl<S: ByteSource + ?Sized> ByteSource for Box<S> {
    fn len(&self) -> u64 {
        (**self).len()
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        (**self).read_at(offset, buf)
    }
}

/// A file read with positioned reads (`pread`): no seek state, safe to
/// share between threads. Its length is taken once, when it is opened.
#[cfg(not(target_arch = "wasm32"))]
#[derive(Debug)]
pub struct FileSource {
    file: std::fs::File,
    len: u64,
    name: String,
}

#[cfg(not(target_arch = "wasm32"))]
impl FileSource {
    /// Opens `path` for reading.
    ///
    /// Errors: [`Error::Io`] naming the path.
    pub fn open(path: &std::path::Path) -> Result<FileSource> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| Error::io(&name, &e))?;
        FileSource::new(file, name)
    }

    /// Wraps an open `file`; `name` names it in errors.
    ///
    /// Errors: [`Error::Io`] when its length cannot be read.
    pub fn new(file: std::fs::File, name: impl Into<String>) -> Result<FileSource> {
        let name = name.into();
        let len = file.metadata().map_err(|e| Error::io(&name, &e))?.len();
        Ok(FileSource { file, len, name })
    }
}

#[cfg(not(target_arch = "wasm32"))]
impl ByteSource for FileSource {
    fn len(&self) -> u64 {
        self.len
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        if u128::from(offset) + buf.len() as u128 > u128::from(self.len) {
            return Err(past_end(offset, buf.len(), self.len));
        }
        read_exact_at(&self.file, offset, buf).map_err(|e| Error::io(&self.name, &e))
    }
}

/// A bare file; its length is read from its metadata at every call (prefer
/// [`FileSource`], which also names the file in errors).
#[cfg(not(target_arch = "wasm32"))]
impl ByteSource for std::fs::File {
    fn len(&self) -> u64 {
        self.metadata().map(|m| m.len()).unwrap_or(0)
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        read_exact_at(self, offset, buf).map_err(|e| Error::io("region bundle file", &e))
    }
}

#[cfg(all(not(target_arch = "wasm32"), unix))]
fn read_exact_at(file: &std::fs::File, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
    std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
}

#[cfg(all(not(target_arch = "wasm32"), windows))]
fn read_exact_at(file: &std::fs::File, mut offset: u64, mut buf: &mut [u8]) -> std::io::Result<()> {
    use std::os::windows::fs::FileExt;
    while !buf.is_empty() {
        match file.seek_read(buf, offset)? {
            0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            n => {
                let rest = std::mem::take(&mut buf);
                buf = &mut rest[n..];
                offset += n as u64;
            }
        }
    }
    Ok(())
}

/// A source that counts what is read from the one it wraps: how many bytes a
/// step of the reader costs (tests, benchmarks, a network source's budget).
#[derive(Debug, Default)]
pub struct Counting<S> {
    inner: S,
    bytes: AtomicU64,
    reads: AtomicU64,
}

impl<S> Counting<S> {
    /// Wraps `inner` with counts at 0.
    pub fn new(inner: S) -> Counting<S> {
        Counting { inner, bytes: AtomicU64::new(0), reads: AtomicU64::new(0) }
    }

    /// Bytes read since creation or the last [`Counting::reset`].
    pub fn bytes_read(&self) -> u64 {
        self.bytes.load(Ordering::Relaxed)
    }

    /// Calls of [`ByteSource::read_at`] since creation or the last reset.
    pub fn reads(&self) -> u64 {
        self.reads.load(Ordering::Relaxed)
    }

    /// Sets both counts to 0.
    pub fn reset(&self) {
        self.bytes.store(0, Ordering::Relaxed);
        self.reads.store(0, Ordering::Relaxed);
    }

    /// The wrapped source.
    pub fn into_inner(self) -> S {
        self.inner
    }
}

impl<S: ByteSource> ByteSource for Counting<S> {
    fn len(&self) -> u64 {
        self.inner.len()
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> Result<()> {
        self.bytes.fetch_add(buf.len() as u64, Ordering::Relaxed);
        self.reads.fetch_add(1, Ordering::Relaxed);
        self.inner.read_at(offset, buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_reads_in_range_and_refuses_past_the_end() {
        let v: Vec<u8> = (0..10).collect();
        let mut buf = [0u8; 3];
        v.read_at(7, &mut buf).unwrap();
        assert_eq!(buf, [7, 8, 9]);
        assert!(v.read_at(8, &mut buf).is_err());
        assert!(v.read_at(u64::MAX, &mut buf).is_err());
        let a: Arc<[u8]> = v.clone().into();
        a.read_at(0, &mut buf).unwrap();
        assert_eq!(buf, [0, 1, 2]);
        v.read_at(10, &mut []).unwrap();
    }

    #[cfg(not(target_arch = "wasm32"))]
    #[test]
    fn a_file_is_read_at_offsets_and_counted() {
        let path = std::env::temp_dir().join(format!("skyloc-source-{}", std::process::id()));
        std::fs::write(&path, (0u8..100).collect::<Vec<_>>()).unwrap();
        let src = Counting::new(FileSource::open(&path).unwrap());
        let mut buf = [0u8; 4];
        src.read_at(96, &mut buf).unwrap();
        assert_eq!(buf, [96, 97, 98, 99]);
        assert!(src.read_at(97, &mut buf).is_err());
        assert_eq!((src.bytes_read(), src.reads()), (8, 2));
        std::fs::remove_file(&path).unwrap();
    }
}
