//! File reads and writes, gzip-compressed or not, and the bounds every read keeps: a reader
//! never takes more memory than the header's voxels need, whatever the file claims or holds.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

use flate2::Compression;
use flate2::read::MultiGzDecoder;
use flate2::write::GzEncoder;

use crate::error::{ImagingError, format_err, read_err, write_err};

/// The two bytes that start every gzip stream.
pub const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Voxels a volume may have: 2^29 (2 GiB as `f32`; a 512 x 512 x 2048 CT).
pub const MAX_VOXELS: usize = 1 << 29;

/// The number of voxels of `dims`, refused beyond [`MAX_VOXELS`].
pub fn voxel_count(dims: [usize; 3], path: &Path) -> Result<usize, ImagingError> {
    dims.iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .filter(|&n| n <= MAX_VOXELS)
        .ok_or_else(|| {
            format_err(
                path,
                format!("dims {dims:?}: more than the {MAX_VOXELS} voxels read at most"),
            )
        })
}

/// `path` opened for reading, with its length; a device (`/dev/zero`), a pipe or a folder is
/// refused before anything is read.
pub fn open_file(path: &Path) -> Result<(File, u64), ImagingError> {
    otodrill_formats::error::open_regular(path).map_err(|e| read_err(path, e))
}

/// `path` as a stream of its bytes, gunzipped when it starts with the gzip magic; whether it
/// was compressed.
pub fn open_maybe_gz(path: &Path) -> Result<(Box<dyn Read>, bool), ImagingError> {
    let (file, _) = open_file(path)?;
    let mut r = BufReader::new(file);
    let head = std::io::BufRead::fill_buf(&mut r).map_err(|e| read_err(path, e))?;
    Ok(if head.starts_with(&GZIP_MAGIC) {
        (Box::new(MultiGzDecoder::new(r)), true)
    } else {
        (Box::new(r), false)
    })
}

/// At most `n` bytes of `r`, the rest left unread.
fn take_to_end(r: impl Read, n: usize) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    r.take(n as u64).read_to_end(&mut out)?;
    Ok(out)
}

/// The first `n` bytes of `r` (fewer if it ends), the rest left unread.
pub fn read_prefix(r: impl Read, n: usize, path: &Path) -> Result<Vec<u8>, ImagingError> {
    take_to_end(r, n).map_err(|e| format_err(path, format!("reading the file: {e}")))
}

/// Up to `limit` bytes of `r`, and whether more followed (what a header did not account for).
pub fn read_at_most(
    r: impl Read,
    limit: usize,
    path: &Path,
) -> Result<(Vec<u8>, bool), ImagingError> {
    let mut out = take_to_end(r, limit + 1)
        .map_err(|e| format_err(path, format!("reading the data: {e}")))?;
    let more = out.len() > limit;
    out.truncate(limit);
    Ok((out, more))
}

/// Decompresses a gzip stream (all members) of at most `limit` bytes: one that expands past
/// it is refused before the memory is taken. `path` names it in errors.
pub fn gunzip(data: &[u8], limit: usize, path: &Path) -> Result<Vec<u8>, ImagingError> {
    let out = take_to_end(MultiGzDecoder::new(data), limit + 1)
        .map_err(|e| format_err(path, format!("bad gzip data: {e}")))?;
    if out.len() > limit {
        return Err(format_err(
            path,
            format!("gzip data expands past the {limit} bytes its header's voxels take"),
        ));
    }
    Ok(out)
}

/// Compresses `data` with gzip (fast level: CT volumes are large and mostly background).
pub fn gzip(data: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut enc = GzEncoder::new(Vec::with_capacity(data.len() / 4), Compression::fast());
    enc.write_all(data)?;
    enc.finish()
}

/// Writes `data` to `path`, gzip-compressed when `compress`.
pub fn write_file(path: &Path, data: &[u8], compress: bool) -> Result<(), ImagingError> {
    let result = if compress {
        gzip(data).and_then(|bytes| std::fs::write(path, bytes))
    } else {
        std::fs::write(path, data)
    };
    result.map_err(|e| write_err(path, e))
}
