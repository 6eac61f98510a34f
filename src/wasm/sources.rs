//! Byte sources and sinks of the worker: a bundle served by the page's own
//! origin (HTTP `Range`), a user's `File` or an Origin Private File System
//! file (`Blob` slices), the files a user dropped ([`BlobFiles`]), and an OPFS
//! file written through its synchronous access handle ([`SyncHandleSink`]).

use wasm_bindgen::prelude::*;

use crate::error::Error;
use crate::geo::georef::FileSet;
use crate::region::bundle::ByteSource;

/// A bundle served by the page's own origin, read by HTTP `Range` requests:
/// synchronous `XMLHttpRequest`s, which a Web Worker may make (the worker
/// runs the pipeline synchronously, and the reads happen inside it).
pub(super) struct HttpRangeSource {
    pub(super) url: String,
    pub(super) len: u64,
}

impl HttpRangeSource {
    fn fetch(&self, offset: u64, buf: &mut [u8]) -> std::result::Result<(), String> {
        let last = offset + buf.len() as u64 - 1;
        let xhr = web_sys::XmlHttpRequest::new().map_err(describe_js)?;
        xhr.open_with_async("GET", &self.url, false).map_err(describe_js)?;
        xhr.set_request_header("Range", &format!("bytes={offset}-{last}")).map_err(describe_js)?;
        xhr.set_response_type(web_sys::XmlHttpRequestResponseType::Arraybuffer);
        xhr.send().map_err(describe_js)?;
        let status = xhr.status().map_err(describe_js)?;
        let whole = status == 200 && offset == 0 && buf.len() as u64 == self.len;
        if status != 206 && !whole {
            return Err(format!(
                "HTTP {status} for bytes {offset}–{last} (the server must answer Range requests)"
            ));
        }
        let body = js_sys::Uint8Array::new(&xhr.response().map_err(describe_js)?);
        if body.length() as usize != buf.len() {
            return Err(format!("{} bytes came for the {} asked", body.length(), buf.len()));
        }
        body.copy_to(buf);
        Ok(())
    }
}

impl ByteSource for HttpRangeSource {
    fn len(&self) -> u64 {
        self.len
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> crate::Result<()> {
        if buf.is_empty() {
            return Ok(());
        }
        if offset.checked_add(buf.len() as u64).is_none_or(|end| end > self.len) {
            return Err(Error::bad_input(
                "bundle",
                format!("bytes past its end ({}) asked", self.len),
            ));
        }
        self.fetch(offset, buf).map_err(|why| Error::bad_input(format!("bundle {}", self.url), why))
    }
}

/// A user's bundle file (a `File` is a `Blob`), read slice by slice with
/// `FileReaderSync`: nothing but the slices a photo needs is copied.
pub(super) struct BlobSource {
    pub(super) blob: web_sys::Blob,
}

// A `Blob` handle is a JS object, usable only on the thread that made it. This
// build has no WebAssembly threads (no `atomics` target feature), so nothing
// here ever crosses a thread; with threads these impls would not compile.
#[cfg(not(target_feature = "atomics"))]
unsafe impl Send for BlobSource {}
#[cfg(not(target_feature = "atomics"))]
unsafe impl Sync for BlobSource {}

impl ByteSource for BlobSource {
    fn len(&self) -> u64 {
        self.blob.size() as u64
    }

    fn read_at(&self, offset: u64, buf: &mut [u8]) -> crate::Result<()> {
        read_blob(&self.blob, offset, buf, "bundle file")
    }
}

/// Fills `buf` from byte `offset` of `blob` (a slice read by
/// `FileReaderSync`); `what` names it in errors.
fn read_blob(blob: &web_sys::Blob, offset: u64, buf: &mut [u8], what: &str) -> crate::Result<()> {
    if buf.is_empty() {
        return Ok(());
    }
    let len = blob.size() as u64;
    let end = offset.saturating_add(buf.len() as u64);
    if end > len {
        return Err(Error::bad_input(what, format!("bytes past its end ({len}) asked")));
    }
    let read = || -> std::result::Result<js_sys::Uint8Array, JsValue> {
        let slice = blob.slice_with_f64_and_f64(offset as f64, end as f64)?;
        let bytes = web_sys::FileReaderSync::new()?.read_as_array_buffer(&slice)?;
        Ok(js_sys::Uint8Array::new(&bytes))
    };
    let body = read().map_err(|e| Error::bad_input(what, describe_js(e)))?;
    if body.length() as usize != buf.len() {
        return Err(Error::bad_input(what, "a slice came back short: was the file changed?"));
    }
    body.copy_to(buf);
    Ok(())
}

/// The files a user dropped or picked (a folder's, or loose ones), by the
/// names the page gives them (relative paths inside the dropped folder).
pub(super) struct BlobFiles {
    label: String,
    /// Sorted by name.
    files: Vec<(String, web_sys::Blob)>,
}

impl BlobFiles {
    /// `names[i]` names `blobs[i]`.
    ///
    /// # Errors
    /// Counts that differ, a name given twice, an element that is not a `Blob`.
    pub(super) fn new(
        label: &str,
        names: Vec<String>,
        blobs: &js_sys::Array,
    ) -> crate::Result<Self> {
        if names.len() != blobs.length() as usize {
            return Err(Error::bad_input("files", "as many names as files are needed"));
        }
        let mut files = Vec::with_capacity(names.len());
        for (name, b) in names.into_iter().zip(blobs.iter()) {
            let blob: web_sys::Blob =
                b.dyn_into().map_err(|_| Error::bad_input(name.clone(), "is not a file"))?;
            files.push((name.replace('\\', "/"), blob));
        }
        files.sort_by(|a, b| a.0.cmp(&b.0));
        if let Some(w) = files.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(Error::bad_input(w[0].0.clone(), "is given twice"));
        }
        Ok(BlobFiles { label: label.to_owned(), files })
    }

    fn get(&self, name: &str) -> crate::Result<&web_sys::Blob> {
        self.files
            .binary_search_by(|(n, _)| n.as_str().cmp(name))
            .map(|i| &self.files[i].1)
            .map_err(|_| Error::bad_input(name, format!("no such file among {}", self.label)))
    }
}

impl FileSet for BlobFiles {
    fn label(&self) -> String {
        self.label.clone()
    }

    fn names(&self) -> Vec<String> {
        self.files.iter().filter(|(n, _)| !n.contains('/')).map(|(n, _)| n.clone()).collect()
    }

    fn contains(&self, name: &str) -> bool {
        self.get(name).is_ok()
    }

    fn size(&self, name: &str) -> crate::Result<u64> {
        Ok(self.get(name)?.size() as u64)
    }

    fn read_at(&self, name: &str, offset: u64, buf: &mut [u8]) -> crate::Result<()> {
        read_blob(self.get(name)?, offset, buf, name)
    }
}

/// An Origin Private File System file written through its synchronous
/// access handle (worker only): the bundle goes to storage as it is built,
/// never whole into memory.
pub(super) struct SyncHandleSink {
    handle: web_sys::FileSystemSyncAccessHandle,
    pos: u64,
}

impl SyncHandleSink {
    /// Writes from the start of the file, which is emptied first.
    pub(super) fn new(
        handle: web_sys::FileSystemSyncAccessHandle,
    ) -> std::result::Result<Self, JsValue> {
        handle.truncate_with_f64(0.0)?;
        Ok(SyncHandleSink { handle, pos: 0 })
    }

    /// The position after the last byte written.
    pub(super) fn position(&self) -> u64 {
        self.pos
    }

    /// Flushes the written bytes to storage.
    pub(super) fn flush_all(&self) -> std::io::Result<()> {
        self.handle.flush().map_err(io_error)
    }
}

/// A JS exception as an I/O error; a full storage says so and what to do.
fn io_error(e: JsValue) -> std::io::Error {
    let text = describe_js(e.clone());
    let quota = js_sys::Reflect::get(&e, &JsValue::from_str("name"))
        .ok()
        .and_then(|n| n.as_string())
        .is_some_and(|n| n == "QuotaExceededError");
    if quota || text.contains("QuotaExceeded") {
        return std::io::Error::other(format!(
            "the browser's storage is full (QuotaExceededError): delete a stored region or free \
             disk space, then build again ({text})"
        ));
    }
    std::io::Error::other(text)
}

impl std::io::Write for SyncHandleSink {
    /// Writes all of `buf` or fails: a short (or impossible) count from the
    /// browser means it refused the rest, as Chromium does when the origin's
    /// quota is reached instead of throwing `QuotaExceededError`.
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let opts = web_sys::FileSystemReadWriteOptions::new();
        opts.set_at(self.pos as f64);
        let n = self.handle.write_with_u8_array_and_options(buf, &opts).map_err(io_error)?;
        if n != buf.len() as f64 {
            return Err(std::io::Error::other(format!(
                "the browser's storage is full (it took {n} of {} bytes): delete a stored \
                 region or free disk space, then build again",
                buf.len()
            )));
        }
        self.pos += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.flush_all()
    }
}

impl std::io::Seek for SyncHandleSink {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        let len = self.handle.get_size().map_err(io_error)? as u64;
        let target = match to {
            std::io::SeekFrom::Start(p) => Some(p),
            std::io::SeekFrom::End(d) => len.checked_add_signed(d),
            std::io::SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = target.ok_or_else(|| std::io::Error::other("seek before the start"))?;
        Ok(self.pos)
    }
}

/// A JS exception in words: a thrown string, or an error's (or a
/// `DOMException`'s) `name: message`.
pub(super) fn describe_js(e: JsValue) -> String {
    if let Some(text) = e.as_string() {
        return text;
    }
    let field =
        |k: &str| js_sys::Reflect::get(&e, &JsValue::from_str(k)).ok().and_then(|v| v.as_string());
    match (field("name"), field("message")) {
        (Some(n), Some(m)) if !m.is_empty() => format!("{n}: {m}"),
        (_, Some(m)) => m,
        (Some(n), None) => n,
        (None, None) => format!("{e:?}"),
    }
}
