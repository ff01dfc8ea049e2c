//! The one error type of this crate. Every message names the file (or `<input>` for text that
//! came from memory) and, where it helps, the line, entry or key, so a user can fix the file.
//! Causes are part of the message (fields named `cause`, not `source`), so an error chain
//! printed with `{:#}` does not repeat them.

use std::fmt;
use std::path::{Path, PathBuf};

use otodrill_geometry::GeometryError;

/// Why a file could not be read, understood or written.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("cannot read {}: {cause}", path.display())]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot write {}: {cause}", path.display())]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    /// Malformed JSON, or JSON of the wrong shape, at `line:column` (1-based).
    #[error("{}:{line}:{column}: {message}", path.display())]
    Json {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// Malformed TOML or an unknown / missing / mistyped key; the message carries line and column.
    #[error("{}: {message}", path.display())]
    Toml { path: PathBuf, message: String },
    /// Well-formed file whose content is wrong at `location` (e.g. "entry 3", "line 7").
    #[error("{}: {location}: {message}", path.display())]
    Invalid {
        path: PathBuf,
        location: String,
        message: String,
    },
    /// Numbers at `location` that are not a rigid pose.
    #[error("{}: {location}: not a pose: {cause}", path.display())]
    Pose {
        path: PathBuf,
        location: String,
        cause: GeometryError,
    },
    /// A system file value out of range or inconsistent; `key` is its dotted TOML path.
    #[error("{}: `{key}`: {message}", path.display())]
    Config {
        path: PathBuf,
        key: String,
        message: String,
    },
    /// Data handed to a writer that the format cannot hold (e.g. a non-finite coordinate).
    #[error("cannot write {what}: {message}")]
    Unwritable { what: String, message: String },
}

/// The name used for text that did not come from a file.
pub const NO_FILE: &str = "<input>";

pub(crate) fn invalid(
    path: &Path,
    location: impl fmt::Display,
    message: impl fmt::Display,
) -> FormatError {
    FormatError::Invalid {
        path: path.to_path_buf(),
        location: location.to_string(),
        message: message.to_string(),
    }
}

pub(crate) fn json_error(path: &Path, e: &serde_json::Error) -> FormatError {
    FormatError::Json {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: strip_position(e.to_string()),
    }
}

/// serde_json appends " at line L column C"; the variant carries those already.
fn strip_position(mut s: String) -> String {
    if let Some(i) = s.rfind(" at line ") {
        s.truncate(i);
    }
    s
}

/// The largest text file read (256 MiB: an hour of poses at 60 Hz is about 25 MB).
pub const MAX_TEXT_BYTES: u64 = 256 << 20;

/// `path` opened for reading, with its length; a device (`/dev/zero`), a pipe or a folder is
/// refused (`InvalidInput`, "not a regular file") before anything is read.
pub fn open_regular(path: &Path) -> std::io::Result<(std::fs::File, u64)> {
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    Ok((file, meta.len()))
}

/// The bytes of `path`, refused before any is read when it is not a regular file (a device
/// such as `/dev/zero`, a pipe) or holds more than `limit` bytes.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, FormatError> {
    use std::io::Read;
    let read_err = |cause| FormatError::Read {
        path: path.to_path_buf(),
        cause,
    };
    let refuse = |message: String| invalid(path, "file", message);
    let (file, len) = open_regular(path).map_err(read_err)?;
    if len > limit {
        return Err(refuse(format!(
            "{len} bytes, more than the {limit} read at most"
        )));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // The file may grow while it is read: never more than the limit.
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(read_err)?;
    if bytes.len() as u64 > limit {
        return Err(refuse(format!("grew past the {limit} bytes read at most")));
    }
    Ok(bytes)
}

pub(crate) fn read_text(path: &Path) -> Result<String, FormatError> {
    let bytes = read_bounded(path, MAX_TEXT_BYTES)?;
    String::from_utf8(bytes).map_err(|e| {
        invalid(
            path,
            format!("byte {}", e.utf8_error().valid_up_to()),
            "not UTF-8 text",
        )
    })
}

pub(crate) fn write_text(path: &Path, text: &str) -> Result<(), FormatError> {
    std::fs::write(path, text).map_err(|cause| FormatError::Write {
        path: path.to_path_buf(),
        cause,
    })
}

pub(crate) fn unwritable(what: impl fmt::Display, message: impl fmt::Display) -> FormatError {
    FormatError::Unwritable {
        what: what.to_string(),
        message: message.to_string(),
    }
}
