//! The files of a region's reference imagery, wherever they are: a folder on
//! disk ([`DiskFolder`], native), bytes in memory ([`MemoryFiles`]), or the
//! files a user dropped into the page (read in slices by the worker).
//!
//! Discovery ([`super::discover_region`]) and the bundle build
//! ([`crate::region::build`]) read a [`FileSet`] only, so `skyloc bundle` and
//! the page's build run the same code on the same files.

use std::io::{Read, Seek, SeekFrom};

use crate::error::{Error, Result};

/// A set of named files, read by offset.
///
/// Names are relative paths with `/` separators. [`FileSet::names`] lists
/// the top level only (discovery is not recursive); an index file's rows
/// may name files below it, which [`FileSet::contains`] and the readers
/// accept.
pub trait FileSet {
    /// The set as shown in errors (a folder's path, "dropped files").
    fn label(&self) -> String;

    /// The top-level file names, sorted.
    fn names(&self) -> Vec<String>;

    /// Whether the file `name` exists.
    fn contains(&self, name: &str) -> bool;

    /// The length of file `name`, bytes.
    ///
    /// # Errors
    /// [`Error::Io`] or [`Error::BadInput`] for a file that is absent or unreadable.
    fn size(&self, name: &str) -> Result<u64>;

    /// Fills `buf` from byte `offset` of file `name`.
    ///
    /// # Errors
    /// A read past the file's end or a failed read, naming the file.
    fn read_at(&self, name: &str, offset: u64, buf: &mut [u8]) -> Result<()>;

    /// The file `name` as shown in errors (its path, for a folder).
    fn shown(&self, name: &str) -> String {
        name.to_owned()
    }
}

/// Whether `name` is a plain relative path (no `..`, no root, no empty part).
pub fn is_plain_relative(name: &str) -> bool {
    !name.is_empty()
        && name.split('/').all(|c| !c.is_empty() && c != "." && c != "..")
        && !name.contains('\\')
        && !name.contains(':')
}

/// The whole of file `name`, at most `limit` bytes (`what` names the kind of
/// file in errors).
///
/// # Errors
/// [`Error::LimitExceeded`] for a longer file (checked before reading), and
/// the set's read errors.
pub fn read_all(files: &dyn FileSet, name: &str, limit: u64, what: &str) -> Result<Vec<u8>> {
    let len = files.size(name)?;
    if len > limit {
        return Err(Error::limit(format!("{}: {what} bytes", files.shown(name)), limit, len));
    }
    let mut buf = vec![0u8; len as usize];
    files.read_at(name, 0, &mut buf)?;
    Ok(buf)
}

/// File `name` as text (UTF-8, a leading byte-order mark dropped), at most
/// `limit` bytes.
///
/// # Errors
/// As [`read_all`], and [`Error::BadInput`] for bytes that are not UTF-8.
pub fn read_text(files: &dyn FileSet, name: &str, limit: u64, what: &str) -> Result<String> {
    let bytes = read_all(files, name, limit, what)?;
    crate::files::text_of(bytes, &files.shown(name), what)
}

/// A `Read + Seek` view of one file of a set (for decoders that read a
/// header or tags only, never the whole file).
pub struct FileReader<'a> {
    files: &'a dyn FileSet,
    name: String,
    len: u64,
    pos: u64,
}

impl<'a> FileReader<'a> {
    /// A reader at the start of file `name`.
    ///
    /// # Errors
    /// As [`FileSet::size`].
    pub fn open(files: &'a dyn FileSet, name: &str) -> Result<FileReader<'a>> {
        let len = files.size(name)?;
        Ok(FileReader { files, name: name.to_owned(), len, pos: 0 })
    }
}

impl Read for FileReader<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = (self.len.saturating_sub(self.pos)).min(buf.len() as u64) as usize;
        if n == 0 {
            return Ok(0);
        }
        self.files
            .read_at(&self.name, self.pos, &mut buf[..n])
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        self.pos += n as u64;
        Ok(n)
    }
}

impl Seek for FileReader<'_> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let target = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => self.len.checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        let Some(p) = target else {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "seek before start"));
        };
        self.pos = p;
        Ok(p)
    }
}

/// Files held in memory, by name (tests, and the page's small sidecars).
#[derive(Clone, Debug, Default)]
pub struct MemoryFiles {
    label: String,
    files: Vec<(String, Vec<u8>)>,
}

impl MemoryFiles {
    /// An empty set shown as `label` in errors.
    pub fn new(label: impl Into<String>) -> MemoryFiles {
        MemoryFiles { label: label.into(), files: Vec::new() }
    }

    /// Adds (or replaces) file `name`.
    pub fn insert(&mut self, name: impl Into<String>, bytes: Vec<u8>) -> &mut Self {
        let name = name.into();
        self.files.retain(|(n, _)| *n != name);
        self.files.push((name, bytes));
        self.files.sort_by(|a, b| a.0.cmp(&b.0));
        self
    }

    fn get(&self, name: &str) -> Result<&[u8]> {
        self.files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.as_slice())
            .ok_or_else(|| Error::bad_input(name, format!("no such file in {}", self.label)))
    }
}

impl FileSet for MemoryFiles {
    fn label(&self) -> String {
        self.label.clone()
    }

    fn names(&self) -> Vec<String> {
        self.files.iter().filter(|(n, _)| !n.contains('/')).map(|(n, _)| n.clone()).collect()
    }

    fn contains(&self, name: &str) -> bool {
        self.files.iter().any(|(n, _)| n == name)
    }

    fn size(&self, name: &str) -> Result<u64> {
        self.get(name).map(|b| b.len() as u64)
    }

    fn read_at(&self, name: &str, offset: u64, buf: &mut [u8]) -> Result<()> {
        let bytes = self.get(name)?;
        let end = offset.checked_add(buf.len() as u64).filter(|&e| e <= bytes.len() as u64);
        let Some(end) = end else {
            return Err(Error::bad_input(
                name,
                format!("bytes past its end ({}) asked", bytes.len()),
            ));
        };
        buf.copy_from_slice(&bytes[offset as usize..end as usize]);
        Ok(())
    }
}

/// The regular files of a folder on disk (native).
#[cfg(not(target_arch = "wasm32"))]
#[derive(Clone, Debug)]
pub struct DiskFolder {
    dir: std::path::PathBuf,
    names: Vec<String>,
}

#[cfg(not(target_arch = "wasm32"))]
impl DiskFolder {
    /// Lists `dir`'s regular files (not recursive; names that are not UTF-8
    /// are left out).
    ///
    /// # Errors
    /// [`Error::Io`] when the folder cannot be listed.
    pub fn open(dir: &std::path::Path) -> Result<DiskFolder> {
        let shown = dir.display().to_string();
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(&shown, &e))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_file())
            .filter_map(|e| e.file_name().to_str().map(str::to_owned))
            .collect();
        names.sort();
        Ok(DiskFolder { dir: dir.to_owned(), names })
    }

    /// The path of file `name`.
    pub fn path(&self, name: &str) -> std::path::PathBuf {
        self.dir.join(name)
    }
}

#[cfg(not(target_arch = "wasm32"))]
impl FileSet for DiskFolder {
    fn label(&self) -> String {
        self.dir.display().to_string()
    }

    fn names(&self) -> Vec<String> {
        self.names.clone()
    }

    fn contains(&self, name: &str) -> bool {
        is_plain_relative(name) && self.path(name).is_file()
    }

    fn size(&self, name: &str) -> Result<u64> {
        let p = self.path(name);
        std::fs::metadata(&p).map(|m| m.len()).map_err(|e| Error::io(p.display().to_string(), &e))
    }

    fn read_at(&self, name: &str, offset: u64, buf: &mut [u8]) -> Result<()> {
        let p = self.path(name);
        let io = |e: std::io::Error| Error::io(p.display().to_string(), &e);
        let mut f = std::fs::File::open(&p).map_err(io)?;
        f.seek(SeekFrom::Start(offset)).map_err(io)?;
        f.read_exact(buf).map_err(io)
    }

    fn shown(&self, name: &str) -> String {
        self.path(name).display().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reader_reads_and_seeks_like_a_cursor() {
        let mut files = MemoryFiles::new("t");
        files.insert("a.bin", (0u8..100).collect());
        let mut r = FileReader::open(&files, "a.bin").unwrap();
        let mut buf = [0u8; 10];
        r.seek(SeekFrom::Start(95)).unwrap();
        assert_eq!(r.read(&mut buf).unwrap(), 5);
        assert_eq!(&buf[..5], &[95, 96, 97, 98, 99]);
        assert_eq!(r.read(&mut buf).unwrap(), 0);
        r.seek(SeekFrom::End(-100)).unwrap();
        r.read_exact(&mut buf).unwrap();
        assert_eq!(buf[9], 9);
        assert!(r.seek(SeekFrom::Current(-1000)).is_err());
    }

    #[test]
    fn read_all_refuses_a_file_over_the_limit_before_reading() {
        let mut files = MemoryFiles::new("t");
        files.insert("big", vec![0; 1000]);
        let e = read_all(&files, "big", 999, "image").unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::Limits, "{e}");
        assert_eq!(read_all(&files, "big", 1000, "image").unwrap().len(), 1000);
    }

    #[test]
    fn only_top_level_names_are_listed_and_paths_must_be_plain() {
        let mut files = MemoryFiles::new("t");
        files.insert("map.csv", vec![]).insert("tiles/a.png", vec![]);
        assert_eq!(files.names(), vec!["map.csv".to_owned()]);
        assert!(files.contains("tiles/a.png"));
        for bad in ["", "../x", "/etc/passwd", "a//b", "./a", "a\\b", "C:x"] {
            assert!(!is_plain_relative(bad), "{bad:?}");
        }
        assert!(is_plain_relative("tiles/a.png"));
    }
}
