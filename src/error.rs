//! The crate's one error type, partitioned by who is at fault.
//!
//! Modelled on `image::ImageError`: a caller can decide what to do from
//! [`Error::kind`] alone (show the user a message for [`ErrorKind::BadInput`],
//! offer another format for [`ErrorKind::Unsupported`], raise a limit for
//! [`ErrorKind::Limits`], report a bug for [`ErrorKind::Internal`]), while
//! the variants carry structured fields for programs and a `Display` text a
//! person can act on.
//!
//! "Not enough evidence to localize" is **not** an error: stages report it in
//! their result types (for example [`crate::geometry::pnp::PnpOutcome`]). Errors are for
//! inputs the pipeline cannot work with at all.

use std::fmt;

/// Who is at fault for an [`Error`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The input is malformed, corrupt, inconsistent or out of range.
    BadInput,
    /// The input is well formed but uses a feature skyloc does not implement.
    Unsupported,
    /// The input exceeds a configured resource limit (bytes, pixels, counts).
    Limits,
    /// A bug or an unexpected numerical failure inside skyloc.
    Internal,
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ErrorKind::BadInput => "bad input",
            ErrorKind::Unsupported => "unsupported",
            ErrorKind::Limits => "limit exceeded",
            ErrorKind::Internal => "internal error",
        })
    }
}

/// Every failure skyloc reports.
///
/// `what` fields name the thing that failed (a file, a parameter, a stage),
/// so a message reads "bad input: tile map.csv row 3: latitude 912 is out of
/// range" rather than "parse error".
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// Malformed, corrupt or inconsistent input data or parameters.
    BadInput { what: String, reason: String },
    /// Well-formed input that uses something skyloc does not implement
    /// (a CRS, an image format, a TIFF layout).
    Unsupported { what: String, reason: String },
    /// A resource limit for untrusted input was exceeded.
    LimitExceeded { what: String, limit: u64, got: u64 },
    /// Too few correspondences for an estimator that was asked to run.
    TooFewMatches { needed: usize, got: usize },
    /// A file could not be read or written.
    Io { path: String, reason: String },
    /// A bug or numerical failure inside skyloc.
    Internal { what: String, reason: String },
}

impl Error {
    /// Who is at fault.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::BadInput { .. } | Error::TooFewMatches { .. } | Error::Io { .. } => {
                ErrorKind::BadInput
            }
            Error::Unsupported { .. } => ErrorKind::Unsupported,
            Error::LimitExceeded { .. } => ErrorKind::Limits,
            Error::Internal { .. } => ErrorKind::Internal,
        }
    }

    /// A [`Error::BadInput`] naming `what` failed and why.
    pub fn bad_input(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::BadInput { what: what.into(), reason: reason.into() }
    }

    /// An [`Error::Unsupported`] naming `what` and why.
    pub fn unsupported(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Unsupported { what: what.into(), reason: reason.into() }
    }

    /// An [`Error::Internal`] naming `what` failed and why.
    pub fn internal(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Internal { what: what.into(), reason: reason.into() }
    }

    /// An [`Error::LimitExceeded`] for `what`.
    pub fn limit(what: impl Into<String>, limit: u64, got: u64) -> Self {
        Error::LimitExceeded { what: what.into(), limit, got }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<String>, err: &std::io::Error) -> Self {
        Error::Io { path: path.into(), reason: err.to_string() }
    }

    /// Prefixes the `what` of this error with `context` ("bundle: " + "tile 3"),
    /// like `anyhow::Context`, keeping the variant and its fields.
    pub fn context(self, context: impl fmt::Display) -> Self {
        let prefix = |w: String| format!("{context}: {w}");
        match self {
            Error::BadInput { what, reason } => Error::BadInput { what: prefix(what), reason },
            Error::Unsupported { what, reason } => {
                Error::Unsupported { what: prefix(what), reason }
            }
            Error::LimitExceeded { what, limit, got } => {
                Error::LimitExceeded { what: prefix(what), limit, got }
            }
            Error::Io { path, reason } => Error::Io { path: prefix(path), reason },
            Error::Internal { what, reason } => Error::Internal { what: prefix(what), reason },
            e @ Error::TooFewMatches { .. } => e,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::BadInput { what, reason } => write!(f, "bad input: {what}: {reason}"),
            Error::Unsupported { what, reason } => write!(f, "unsupported: {what}: {reason}"),
            Error::LimitExceeded { what, limit, got } => {
                write!(f, "limit exceeded: {what}: {got} is more than the limit of {limit}")
            }
            Error::TooFewMatches { needed, got } => {
                write!(f, "too few matches: needed at least {needed}, got {got}")
            }
            Error::Io { path, reason } => write!(f, "cannot read or write {path}: {reason}"),
            Error::Internal { what, reason } => write!(f, "internal error: {what}: {reason}"),
        }
    }
}

impl std::error::Error for Error {}

/// Most characters of input text an error message repeats (a file name, a
/// CSV field, a header line, a JSON value): longer text is cut to this, so an
/// error never echoes a whole line of a hostile file to the terminal.
pub const MAX_ECHOED_CHARS: usize = 80;

/// `text` as a quoted string for an error message, cut after
/// [`MAX_ECHOED_CHARS`] characters with its full length noted:
/// `"abc"`, or `"abcd…"… (1234567 characters)`.
pub fn excerpt(text: &str) -> String {
    let total = text.chars().count();
    if total <= MAX_ECHOED_CHARS {
        return format!("{text:?}");
    }
    let head: String = text.chars().take(MAX_ECHOED_CHARS).collect();
    format!("{head:?}… ({total} characters)")
}

/// The reason of a `serde_json` error for an error message: its text (which
/// may quote values from the input) cut after [`MAX_ECHOED_CHARS`] characters,
/// then the line and column it gives.
pub fn json_reason(e: &serde_json::Error) -> String {
    let text = e.to_string();
    let message = match text.rsplit_once(" at line ") {
        Some((m, _)) if e.line() > 0 => m,
        _ => text.as_str(),
    };
    let cut: String = message.chars().take(MAX_ECHOED_CHARS).collect();
    let cut = if cut.len() < message.len() { format!("{cut}…") } else { cut };
    if e.line() > 0 {
        format!("{cut} at line {} column {}", e.line(), e.column())
    } else {
        cut
    }
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Adds [`Error::context`] to any `Result<_, Error>`.
pub trait ResultExt<T> {
    /// Prefixes the error's `what` with `context`.
    fn context(self, context: impl fmt::Display) -> Result<T>;
    /// Like [`ResultExt::context`], with the context built only on error.
    fn with_context<C: fmt::Display>(self, f: impl FnOnce() -> C) -> Result<T>;
}

impl<T> ResultExt<T> for Result<T> {
    fn context(self, context: impl fmt::Display) -> Result<T> {
        self.map_err(|e| e.context(context))
    }
    fn with_context<C: fmt::Display>(self, f: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| e.context(f()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_partition_by_fault() {
        assert_eq!(Error::bad_input("a", "b").kind(), ErrorKind::BadInput);
        assert_eq!(Error::unsupported("a", "b").kind(), ErrorKind::Unsupported);
        assert_eq!(Error::limit("a", 1, 2).kind(), ErrorKind::Limits);
        assert_eq!(Error::internal("a", "b").kind(), ErrorKind::Internal);
        assert_eq!(Error::TooFewMatches { needed: 3, got: 1 }.kind(), ErrorKind::BadInput);
    }

    #[test]
    fn echoed_input_is_cut() {
        assert_eq!(excerpt("name"), "\"name\"");
        let long = "x".repeat(10 * MAX_ECHOED_CHARS);
        let e = excerpt(&long);
        assert!(e.len() < 2 * MAX_ECHOED_CHARS && e.ends_with("(800 characters)"), "{e}");
        let json = format!("{{\"format\": 1, \"k\": \"{long}\" 3}}");
        let err = serde_json::from_str::<std::collections::BTreeMap<String, u32>>(&json);
        let reason = json_reason(&err.unwrap_err());
        assert!(reason.len() < 2 * MAX_ECHOED_CHARS && reason.contains("at line 1"), "{reason}");
    }

    #[test]
    fn context_prefixes_what_and_keeps_fields() {
        let e: Result<()> = Err(Error::limit("pixels", 10, 20));
        let e = e.context("photo DJI_0018.JPG").unwrap_err();
        assert_eq!(e, Error::limit("photo DJI_0018.JPG: pixels", 10, 20));
        assert_eq!(
            e.to_string(),
            "limit exceeded: photo DJI_0018.JPG: pixels: 20 is more than the limit of 10"
        );
    }
}
