//! NRRD volumes: attached (`.nrrd`) and detached (`.nhdr` + data file), written and read
//! without a NRRD crate (there is no maintained one).
//!
//! Read: magic `NRRD000n`; fields `type` (all the spellings of the NRRD 5 spec for 8- to 64-bit
//! scalars), `dimension: 3`, `sizes`, `endian`, `encoding` `raw`, `gzip`/`gz` or
//! `text`/`ascii`, `space` (`left-posterior-superior`/`LPS`, `right-anterior-superior`/`RAS`,
//! `left-anterior-superior`/`LAS`, or the `scanner-xyz` / `3D-right-handed` synonyms of LPS),
//! `space directions`, `space origin`, `space units` (mm, m, um), `spacings` (used only
//! without `space directions`, then with LPS axes), `data file` (a single file, relative to
//! the header), `line skip`, `byte skip` (-1 = the data is the end of the file, raw only).
//! Comments are ignored; key/value pairs (`key:=value`, where 3D Slicer's segmentations name
//! their segments) are read by [`read_key_values`]. The affine is converted to LPS.
//!
//! Write: `NRRD0004`, `type: float`, `space: left-posterior-superior`, `space directions`,
//! `space origin`, `kinds: domain domain domain`, `endian: little`; `.nrrd` gzip-encoded and
//! attached, `.nhdr` raw with its data in `<stem>.raw` beside it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

use crate::dtype::{DataType, Endian, decode, encode_f32_le};
use crate::error::{ImagingError, format_err, read_err, unsupported, write_err};
use crate::gz;
use crate::volume::{Volume, affine};

/// How the voxels of a NRRD file are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    Raw,
    Gzip,
    Text,
}

/// Reads a NRRD file, attached or detached.
///
/// Reads are bounded by what the header's voxels need: a header longer than [`MAX_HEADER`], a
/// data file outside the header's folder, gzip data that expands past the voxels, or more data
/// than they take, is refused before the memory is taken.
pub fn read_nrrd(path: &Path) -> Result<Volume, ImagingError> {
    let (file, len) = gz::open_file(path)?;
    let mut file = std::io::BufReader::new(file);
    let mut bytes = gz::read_prefix(&mut file, MAX_HEADER, path)?;
    let (fields, data_start) = parse_header(&bytes, path)?;
    if data_start == bytes.len() && len > MAX_HEADER as u64 {
        return Err(format_err(
            path,
            format!("no blank line ends the header in its first {MAX_HEADER} bytes"),
        ));
    }
    let get = |k: &str| fields.get(k).map(String::as_str);
    let dtype = data_type(get("type"), path)?;
    let dims = sizes(get("dimension"), get("sizes"), path)?;
    let endian = match get("endian") {
        None | Some("little") => Endian::Little,
        Some("big") => Endian::Big,
        Some(e) => {
            return Err(format_err(
                path,
                format!("endian {e:?} is not little or big"),
            ));
        }
    };
    let encoding = encoding(get("encoding"), path)?;
    let lps = lps_affine(&fields, path)?;
    let n = gz::voxel_count(dims, path)?;
    let limit = stored_limit(n, dtype, encoding, &fields);
    let voxels = match get("data file").or(get("datafile")) {
        None => {
            let (rest, _) = gz::read_at_most(&mut file, limit, path)?;
            bytes.extend(rest);
            let data = bytes.get(data_start..).unwrap_or(&[]);
            decode_data(data, n, dtype, endian, encoding, &fields, path)?
        }
        Some(name) => {
            let data_path = detached_path(path, name)?;
            let (data_file, data_len) = gz::open_file(&data_path)?;
            if data_len > limit as u64 {
                return Err(format_err(
                    &data_path,
                    format!("{data_len} bytes: more than the header's {n} voxels take"),
                ));
            }
            let (data, _) = gz::read_at_most(data_file, limit, &data_path)?;
            decode_data(&data, n, dtype, endian, encoding, &fields, &data_path)?
        }
    };
    Volume::new(dims, voxels, lps).map_err(|e| format_err(path, e.to_string()))
}

/// The header's key/value pairs (`key:=value`), in their order, keys as written: 3D Slicer's
/// `.seg.nrrd` names its segments this way (`Segment0_Name:=Facial nerve`).
pub fn read_key_values(path: &Path) -> Result<Vec<(String, String)>, ImagingError> {
    let (file, _) = gz::open_file(path)?;
    let mut file = std::io::BufReader::new(file);
    let bytes = gz::read_prefix(&mut file, MAX_HEADER, path)?;
    let (_, end) = parse_header(&bytes, path)?;
    Ok(String::from_utf8_lossy(&bytes[..end])
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once(":="))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect())
}

/// The longest header read (1 MiB; Slicer's are under 1 KiB).
pub const MAX_HEADER: usize = 1 << 20;

/// The most bytes the stored data of `n` voxels may take: raw and gzip the voxels (gzip never
/// grows data by more than a small fraction) plus any `byte skip`, text 32 bytes a voxel, each
/// with 64 KiB for skipped lines.
fn stored_limit(
    n: usize,
    dtype: DataType,
    encoding: Encoding,
    f: &HashMap<String, String>,
) -> usize {
    let skip = f
        .get("byte skip")
        .and_then(|v| v.parse::<usize>().ok())
        .unwrap_or(0)
        .min(1 << 30);
    let raw = n * dtype.size() + skip + (64 << 10);
    match encoding {
        Encoding::Raw => raw,
        Encoding::Gzip => raw + raw / 64,
        Encoding::Text => n * 32 + (64 << 10),
    }
}

/// The header's fields (keys lower-case) and where the attached data starts.
pub fn parse_header(
    bytes: &[u8],
    path: &Path,
) -> Result<(HashMap<String, String>, usize), ImagingError> {
    if !bytes.starts_with(b"NRRD000") {
        return Err(format_err(path, "no NRRD000x magic: not a NRRD file"));
    }
    let mut fields = HashMap::new();
    let mut pos = 0;
    let mut first = true;
    loop {
        let rest = bytes.get(pos..).unwrap_or(&[]);
        let Some(nl) = rest.iter().position(|&b| b == b'\n') else {
            // A detached header may end without the blank line.
            return Ok((fields, bytes.len()));
        };
        let line = String::from_utf8_lossy(&rest[..nl]);
        let line = line.trim_end_matches('\r');
        pos += nl + 1;
        if first {
            first = false;
            continue;
        }
        if line.is_empty() {
            return Ok((fields, pos));
        }
        if line.starts_with('#') || line.contains(":=") {
            continue;
        }
        let Some((key, value)) = line.split_once(": ") else {
            return Err(format_err(
                path,
                format!("header line {line:?} is not \"field: value\""),
            ));
        };
        fields.insert(key.trim().to_ascii_lowercase(), value.trim().to_string());
    }
}

fn data_type(t: Option<&str>, path: &Path) -> Result<DataType, ImagingError> {
    let t = t.ok_or_else(|| format_err(path, "no \"type\" field"))?;
    Ok(match t {
        "signed char" | "int8" | "int8_t" => DataType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => DataType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            DataType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => DataType::U16,
        "int" | "signed int" | "int32" | "int32_t" => DataType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => DataType::U32,
        "float" => DataType::F32,
        "double" => DataType::F64,
        other => return Err(unsupported(path, format!("type {other:?}"))),
    })
}

fn sizes(dim: Option<&str>, sizes: Option<&str>, path: &Path) -> Result<[usize; 3], ImagingError> {
    match dim {
        Some("3") => {}
        Some(d) => {
            return Err(unsupported(
                path,
                format!("dimension {d}: only 3-D volumes"),
            ));
        }
        None => return Err(format_err(path, "no \"dimension\" field")),
    }
    let s = sizes.ok_or_else(|| format_err(path, "no \"sizes\" field"))?;
    let v: Vec<usize> = s
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| format_err(path, format!("sizes {s:?} are not positive integers")))?;
    match v.as_slice() {
        &[a, b, c] if a > 0 && b > 0 && c > 0 => Ok([a, b, c]),
        _ => Err(format_err(
            path,
            format!("sizes {s:?}: need 3 positive integers"),
        )),
    }
}

fn encoding(e: Option<&str>, path: &Path) -> Result<Encoding, ImagingError> {
    match e {
        Some("raw") => Ok(Encoding::Raw),
        Some("gzip" | "gz") => Ok(Encoding::Gzip),
        Some("text" | "txt" | "ascii") => Ok(Encoding::Text),
        Some(other) => Err(unsupported(path, format!("encoding {other:?}"))),
        None => Err(format_err(path, "no \"encoding\" field")),
    }
}

/// A parenthesised vector "(x,y,z)".
fn vector(s: &str, path: &Path) -> Result<Vector3<f64>, ImagingError> {
    let bad = || format_err(path, format!("{s:?} is not a vector (x,y,z)"));
    let inner = s
        .trim()
        .strip_prefix('(')
        .and_then(|r| r.strip_suffix(')'))
        .ok_or_else(bad)?;
    let v: Vec<f64> = inner
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    match v.as_slice() {
        &[x, y, z] if [x, y, z].iter().all(|c| c.is_finite()) => Ok(Vector3::new(x, y, z)),
        _ => Err(bad()),
    }
}

/// Signs that take the file's space to LPS.
fn space_to_lps(space: Option<&str>, path: &Path) -> Result<Vector3<f64>, ImagingError> {
    match space.map(str::to_ascii_lowercase).as_deref() {
        None | Some("left-posterior-superior" | "lps" | "scanner-xyz" | "3d-right-handed") => {
            Ok(Vector3::new(1.0, 1.0, 1.0))
        }
        Some("right-anterior-superior" | "ras") => Ok(Vector3::new(-1.0, -1.0, 1.0)),
        Some("left-anterior-superior" | "las") => Ok(Vector3::new(1.0, -1.0, 1.0)),
        Some(other) => Err(unsupported(path, format!("space {other:?}"))),
    }
}

fn mm_per_unit(units: Option<&str>, path: &Path) -> Result<f64, ImagingError> {
    let Some(u) = units else { return Ok(1.0) };
    let parts: Vec<&str> = u.split_whitespace().map(|p| p.trim_matches('"')).collect();
    let first = parts.first().copied().unwrap_or("mm");
    if parts.iter().any(|p| *p != first) {
        return Err(unsupported(path, format!("mixed space units {u}")));
    }
    match first {
        "mm" | "" => Ok(1.0),
        "m" => Ok(1000.0),
        "um" | "µm" => Ok(1e-3),
        other => Err(unsupported(path, format!("space unit {other:?}"))),
    }
}

fn lps_affine(
    f: &HashMap<String, String>,
    path: &Path,
) -> Result<nalgebra::Matrix4<f64>, ImagingError> {
    let signs = space_to_lps(f.get("space").map(String::as_str), path)?;
    let scale = mm_per_unit(f.get("space units").map(String::as_str), path)?;
    let axes = match f.get("space directions") {
        Some(d) => {
            let cols: Vec<&str> = d.split_whitespace().collect();
            let [a, b, c] = cols.as_slice() else {
                return Err(format_err(
                    path,
                    format!("space directions {d:?}: need 3 vectors"),
                ));
            };
            Matrix3::from_columns(&[vector(a, path)?, vector(b, path)?, vector(c, path)?])
        }
        None => Matrix3::from_diagonal(&spacings(f.get("spacings"), path)?),
    };
    let origin = match f.get("space origin") {
        Some(o) => vector(o, path)?,
        None => Vector3::zeros(),
    };
    let flip = Matrix3::from_diagonal(&signs);
    Ok(affine(&(flip * axes * scale), &(flip * origin * scale)))
}

fn spacings(s: Option<&String>, path: &Path) -> Result<Vector3<f64>, ImagingError> {
    let Some(s) = s else {
        return Ok(Vector3::new(1.0, 1.0, 1.0));
    };
    let v: Vec<f64> = s
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    match v.as_slice() {
        &[a, b, c] if [a, b, c].iter().all(|x| x.is_finite() && *x != 0.0) => {
            Ok(Vector3::new(a, b, c))
        }
        _ => Err(format_err(
            path,
            format!("spacings {s:?}: need 3 non-zero numbers"),
        )),
    }
}

fn detached_path(header: &Path, name: &str) -> Result<PathBuf, ImagingError> {
    if name.starts_with("LIST") || name.split_whitespace().count() > 1 {
        return Err(unsupported(
            header,
            format!("data file {name:?}: only a single data file"),
        ));
    }
    // The data file lies in the header's folder or below it: a header cannot name any path
    // on the machine (`/dev/zero`, `/etc/passwd`, `../..`), symbolic links included.
    let p = Path::new(name);
    let outside = || {
        format_err(
            header,
            format!("data file {name:?} is not inside the header's folder"),
        )
    };
    if !p.is_relative()
        || p.components()
            .any(|c| !matches!(c, std::path::Component::Normal(_)))
    {
        return Err(outside());
    }
    let dir = match header.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let joined = dir.join(p);
    let real = joined.canonicalize().map_err(|e| read_err(&joined, e))?;
    let real_dir = dir.canonicalize().map_err(|e| read_err(dir, e))?;
    if !real.starts_with(&real_dir) {
        return Err(outside());
    }
    Ok(real)
}

fn skip_lines(data: &[u8], lines: usize) -> &[u8] {
    let mut rest = data;
    for _ in 0..lines {
        match rest.iter().position(|&b| b == b'\n') {
            Some(i) => rest = &rest[i + 1..],
            None => return &[],
        }
    }
    rest
}

fn decode_data(
    data: &[u8],
    n: usize,
    dtype: DataType,
    endian: Endian,
    encoding: Encoding,
    f: &HashMap<String, String>,
    path: &Path,
) -> Result<Vec<f32>, ImagingError> {
    let number = |k: &str| -> Result<i64, ImagingError> {
        f.get(k).map_or(Ok(0), |v| {
            v.parse()
                .map_err(|_| format_err(path, format!("{k} {v:?} is not an integer")))
        })
    };
    let data = skip_lines(data, usize::try_from(number("line skip")?).unwrap_or(0));
    let byte_skip = number("byte skip")?;
    let need = n.saturating_mul(dtype.size());
    let unpacked;
    let data = match encoding {
        Encoding::Gzip => {
            let skip = usize::try_from(byte_skip).unwrap_or(0);
            unpacked = gz::gunzip(data, need.saturating_add(skip), path)?;
            &unpacked[..]
        }
        _ => data,
    };
    let data = match byte_skip {
        -1 if encoding == Encoding::Raw => data.get(data.len().saturating_sub(need)..),
        s if s >= 0 => data.get(usize::try_from(s).unwrap_or(usize::MAX)..),
        s => return Err(format_err(path, format!("byte skip {s} is not >= -1"))),
    }
    .unwrap_or(&[]);
    if encoding == Encoding::Text {
        return decode_text(data, n, path);
    }
    decode(data, n, dtype, endian).ok_or_else(|| {
        format_err(
            path,
            format!("data too short: {n} voxels of {} bytes", dtype.size()),
        )
    })
}

fn decode_text(data: &[u8], n: usize, path: &Path) -> Result<Vec<f32>, ImagingError> {
    let text = String::from_utf8_lossy(data);
    let v: Vec<f32> = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty())
        .take(n)
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| format_err(path, "text data has a value that is not a number"))?;
    if v.len() < n {
        return Err(format_err(
            path,
            format!("text data has {} of {n} values", v.len()),
        ));
    }
    Ok(v)
}

fn vec_text(v: &Vector3<f64>) -> String {
    format!("({:.17},{:.17},{:.17})", v.x, v.y, v.z)
}

/// The header text of `volume` (ends with the blank line of an attached file when `data_file`
/// is `None`).
pub fn header_text(volume: &Volume, encoding: Encoding, data_file: Option<&str>) -> String {
    let [nx, ny, nz] = volume.dims();
    let a = volume.axes();
    let enc = match encoding {
        Encoding::Raw => "raw",
        Encoding::Gzip => "gzip",
        Encoding::Text => "text",
    };
    let mut h = format!(
        "NRRD0004\n# Complete NRRD file format specification at:\n\
         # http://teem.sourceforge.net/nrrd/format.html\n# written by otodrill\n\
         type: float\ndimension: 3\nspace: left-posterior-superior\nsizes: {nx} {ny} {nz}\n\
         space directions: {} {} {}\nkinds: domain domain domain\nendian: little\n\
         encoding: {enc}\nspace origin: {}\n",
        vec_text(&a.column(0).into_owned()),
        vec_text(&a.column(1).into_owned()),
        vec_text(&a.column(2).into_owned()),
        vec_text(&volume.origin_lps_mm()),
    );
    match data_file {
        Some(name) => h.push_str(&format!("data file: {name}\n")),
        None => h.push('\n'),
    }
    h
}

/// Writes `volume` as NRRD: `.nhdr` gets a detached raw `<stem>.raw`, anything else (`.nrrd`)
/// an attached gzip-encoded file.
pub fn write_nrrd(path: &Path, volume: &Volume) -> Result<(), ImagingError> {
    let detached = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("nhdr"));
    let data = encode_f32_le(volume.voxels());
    if detached {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("volume");
        let name = format!("{stem}.raw");
        let data_path = path.with_file_name(&name);
        gz::write_file(&data_path, &data, false)?;
        let header = header_text(volume, Encoding::Raw, Some(&name));
        return std::fs::write(path, header).map_err(|e| write_err(path, e));
    }
    let mut bytes = header_text(volume, Encoding::Gzip, None).into_bytes();
    bytes.extend(gz::gzip(&data).map_err(|e| write_err(path, e))?);
    std::fs::write(path, bytes).map_err(|e| write_err(path, e))
}
