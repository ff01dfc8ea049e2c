//! NIfTI-1 single-file volumes (`.nii`, `.nii.gz`), read and written without a NIfTI crate.
//!
//! Read: the 348-byte header in either byte order (told by `sizeof_hdr`); types uint8, int8,
//! uint16, int16, uint32, int32, float32, float64; `scl_slope`/`scl_inter` applied when the
//! slope is non-zero; the voxel-to-world mapping is the **sform** when `sform_code > 0`, else
//! the **qform** (`quatern_b/c/d`, `qoffset_*`, `pixdim`, `qfac = pixdim[0]`) when
//! `qform_code > 0`, else `pixdim` alone (NIfTI's "method 1"); spatial units (m, mm, µm) are
//! converted to mm. NIfTI world space is **RAS**: the affine is turned into LPS by negating its
//! x and y rows. A 4-D file is read only when its extra dimensions are 1. The `.hdr`/`.img`
//! pair (`ni1`) and NIfTI-2 are refused with an error.
//!
//! Write: little-endian `n+1`, float32 voxels, `vox_offset` 352, units mm, and both the sform
//! (exact affine) and a consistent qform (its closest rotation, `qfac` for a left-handed grid),
//! each with code 1 (scanner), as 3D Slicer and nibabel expect.

use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};

use crate::dtype::{DataType, Endian, decode, encode_f32_le};
use crate::error::{ImagingError, format_err, unsupported};
use crate::gz;
use crate::volume::{Volume, affine};

/// Size of the NIfTI-1 header.
pub const HEADER_SIZE: usize = 348;
/// Where written voxels start (header plus the 4-byte extension flag).
const VOX_OFFSET: usize = 352;

/// diag(-1, -1, 1, 1): RAS <-> LPS, its own inverse.
pub fn ras_lps_flip() -> Matrix4<f64> {
    Matrix4::from_diagonal(&nalgebra::Vector4::new(-1.0, -1.0, 1.0, 1.0))
}

/// The fields of a header otodrill uses.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub endian: Endian,
    pub dim: [i16; 8],
    pub datatype: i16,
    pub pixdim: [f32; 8],
    pub vox_offset: f32,
    pub scl_slope: f32,
    pub scl_inter: f32,
    pub xyzt_units: u8,
    pub qform_code: i16,
    pub sform_code: i16,
    pub quatern: [f32; 3],
    pub qoffset: [f32; 3],
    pub srow: [[f32; 4]; 3],
}

/// Reads a NIfTI-1 file (gzip-compressed or not, told by its first bytes).
/// Only the bytes the header accounts for are read: a file or gzip stream that holds more is
/// refused (compressed) or read no further (uncompressed), before the memory is taken.
pub fn read_nifti(path: &Path) -> Result<Volume, ImagingError> {
    let (mut r, compressed) = gz::open_maybe_gz(path)?;
    let mut bytes = gz::read_prefix(&mut r, HEADER_SIZE, path)?;
    let h = parse_header(&bytes, path)?;
    let n = gz::voxel_count(volume_dims(&h, path)?, path)?;
    let size = data_type(h.datatype, path)?.size();
    let offset = data_offset(&h, path)?;
    let need = offset + n * size;
    let (rest, more) = gz::read_at_most(&mut r, need - HEADER_SIZE, path)?;
    if compressed && more {
        return Err(format_err(
            path,
            format!("gzip data expands past the {need} bytes its header accounts for"),
        ));
    }
    bytes.extend(rest);
    parse_nifti(&bytes, path)
}

/// Where the voxels start: `vox_offset`, at least the header's end and at most 1 MiB on.
fn data_offset(h: &Header, path: &Path) -> Result<usize, ImagingError> {
    let offset = h.vox_offset;
    if !(offset.is_finite() && offset >= HEADER_SIZE as f32 && offset <= (1 << 20) as f32) {
        return Err(format_err(
            path,
            format!("vox_offset {offset} is not between the header's end and 1 MiB"),
        ));
    }
    Ok(offset as usize)
}

/// Parses NIfTI-1 bytes (already gunzipped); `path` names them in errors.
pub fn parse_nifti(bytes: &[u8], path: &Path) -> Result<Volume, ImagingError> {
    let h = parse_header(bytes, path)?;
    let dims = volume_dims(&h, path)?;
    let n = gz::voxel_count(dims, path)?;
    let dtype = data_type(h.datatype, path)?;
    let offset = data_offset(&h, path)?;
    let data = bytes.get(offset..).unwrap_or(&[]);
    let mut voxels = decode(data, n, dtype, h.endian).ok_or_else(|| {
        format_err(
            path,
            format!(
                "file too short: {n} voxels of {} bytes after byte {offset}",
                dtype.size()
            ),
        )
    })?;
    let (slope, inter) = (h.scl_slope, h.scl_inter);
    if slope != 0.0 && slope.is_finite() && inter.is_finite() && (slope, inter) != (1.0, 0.0) {
        voxels.iter_mut().for_each(|v| *v = *v * slope + inter);
    }
    let lps = ras_lps_flip() * ras_from_index(&h, path)?;
    Volume::new(dims, voxels, lps).map_err(|e| format_err(path, e.to_string()))
}

struct Reader<'a> {
    bytes: &'a [u8],
    endian: Endian,
}

impl Reader<'_> {
    fn arr<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut a = [0u8; N];
        if let Some(s) = self.bytes.get(at..at + N) {
            a.copy_from_slice(s);
        }
        a
    }
    fn i16(&self, at: usize) -> i16 {
        match self.endian {
            Endian::Little => i16::from_le_bytes(self.arr(at)),
            Endian::Big => i16::from_be_bytes(self.arr(at)),
        }
    }
    fn f32(&self, at: usize) -> f32 {
        match self.endian {
            Endian::Little => f32::from_le_bytes(self.arr(at)),
            Endian::Big => f32::from_be_bytes(self.arr(at)),
        }
    }
}

/// Parses the header: byte order from `sizeof_hdr` (348), magic `n+1`.
pub fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, ImagingError> {
    if bytes.len() < HEADER_SIZE {
        return Err(format_err(
            path,
            format!("{} bytes: too short for a NIfTI-1 header", bytes.len()),
        ));
    }
    let first: [u8; 4] = [bytes[0], bytes[1], bytes[2], bytes[3]];
    let endian = match (i32::from_le_bytes(first), i32::from_be_bytes(first)) {
        (348, _) => Endian::Little,
        (_, 348) => Endian::Big,
        (540, _) | (_, 540) => return Err(unsupported(path, "NIfTI-2 (sizeof_hdr 540)")),
        (le, _) => {
            return Err(format_err(
                path,
                format!("sizeof_hdr is {le}, not 348: not a NIfTI-1 file"),
            ));
        }
    };
    match &bytes[344..348] {
        b"n+1\0" => {}
        b"ni1\0" => return Err(unsupported(path, "a .hdr/.img pair (magic ni1); use .nii")),
        m => return Err(format_err(path, format!("magic {m:?} is not \"n+1\""))),
    }
    let r = Reader { bytes, endian };
    let quad = |at: usize| [r.f32(at), r.f32(at + 4), r.f32(at + 8), r.f32(at + 12)];
    Ok(Header {
        endian,
        dim: std::array::from_fn(|i| r.i16(40 + 2 * i)),
        datatype: r.i16(70),
        pixdim: std::array::from_fn(|i| r.f32(76 + 4 * i)),
        vox_offset: r.f32(108),
        scl_slope: r.f32(112),
        scl_inter: r.f32(116),
        xyzt_units: bytes[123],
        qform_code: r.i16(252),
        sform_code: r.i16(254),
        quatern: [r.f32(256), r.f32(260), r.f32(264)],
        qoffset: [r.f32(268), r.f32(272), r.f32(276)],
        srow: [quad(280), quad(296), quad(312)],
    })
}

fn volume_dims(h: &Header, path: &Path) -> Result<[usize; 3], ImagingError> {
    let nd = h.dim[0];
    if !(1..=7).contains(&nd) {
        return Err(format_err(path, format!("dim[0] = {nd} is not 1..7")));
    }
    let nd = nd as usize;
    let size = |i: usize| if i <= nd { h.dim[i] } else { 1 };
    if let Some(i) = (1..=nd).find(|&i| size(i) < 1) {
        return Err(format_err(
            path,
            format!("dim[{i}] = {} is not positive", size(i)),
        ));
    }
    if let Some(i) = (4..=nd).find(|&i| size(i) != 1) {
        return Err(unsupported(
            path,
            format!(
                "dim[{i}] = {}: only 3-D volumes (a 4-D series is not a CT)",
                size(i)
            ),
        ));
    }
    Ok([size(1) as usize, size(2) as usize, size(3) as usize])
}

fn data_type(code: i16, path: &Path) -> Result<DataType, ImagingError> {
    Ok(match code {
        2 => DataType::U8,
        4 => DataType::I16,
        8 => DataType::I32,
        16 => DataType::F32,
        64 => DataType::F64,
        256 => DataType::I8,
        512 => DataType::U16,
        768 => DataType::U32,
        other => return Err(unsupported(path, format!("datatype {other}"))),
    })
}

/// Millimetres per spatial unit of `xyzt_units` (0 unknown is taken as mm).
fn mm_per_unit(units: u8, path: &Path) -> Result<f64, ImagingError> {
    match units & 0x07 {
        0 | 2 => Ok(1.0),
        1 => Ok(1000.0),
        3 => Ok(1e-3),
        other => Err(format_err(
            path,
            format!("spatial unit code {other} is not m, mm or um"),
        )),
    }
}

/// The voxel-index to RAS mm affine chosen by the header's codes.
pub fn ras_from_index(h: &Header, path: &Path) -> Result<Matrix4<f64>, ImagingError> {
    let scale = mm_per_unit(h.xyzt_units, path)?;
    let mut m = if h.sform_code > 0 {
        let mut m = Matrix4::identity();
        for (r, row) in h.srow.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                m[(r, c)] = f64::from(*v);
            }
        }
        m
    } else if h.qform_code > 0 {
        qform_affine(h)
    } else {
        let p = |i: usize| f64::from(h.pixdim[i]);
        affine(
            &Matrix3::from_diagonal(&Vector3::new(p(1), p(2), p(3))),
            &Vector3::zeros(),
        )
    };
    if m.iter().any(|v| !v.is_finite()) {
        return Err(format_err(
            path,
            "the chosen sform/qform has a non-finite number",
        ));
    }
    m.fixed_view_mut::<3, 4>(0, 0).scale_mut(scale);
    Ok(m)
}

/// The qform: rotation from (b, c, d) with a = sqrt(1 - b² - c² - d²), columns scaled by
/// pixdim 1..3 (the third times qfac), offset `qoffset` (NIfTI-1 standard, method 2).
fn qform_affine(h: &Header) -> Matrix4<f64> {
    let [b, c, d] = h.quatern.map(f64::from);
    let s = b * b + c * c + d * d;
    let (a, b, c, d) = if s > 1.0 {
        let n = s.sqrt();
        (0.0, b / n, c / n, d / n)
    } else {
        ((1.0 - s).sqrt(), b, c, d)
    };
    let r = Matrix3::new(
        a * a + b * b - c * c - d * d,
        2.0 * (b * c - a * d),
        2.0 * (b * d + a * c),
        2.0 * (b * c + a * d),
        a * a + c * c - b * b - d * d,
        2.0 * (c * d - a * b),
        2.0 * (b * d - a * c),
        2.0 * (c * d + a * b),
        a * a + d * d - c * c - b * b,
    );
    let pix = |i: usize| match f64::from(h.pixdim[i]) {
        p if p > 0.0 => p,
        _ => 1.0,
    };
    let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
    let axes = r * Matrix3::from_diagonal(&Vector3::new(pix(1), pix(2), qfac * pix(3)));
    affine(&axes, &Vector3::from(h.qoffset.map(f64::from)))
}

/// The qform of an RAS affine: (quatern b, c, d), pixdim 1..3 and qfac. The rotation is the
/// closest one to the normalised axes (exact unless the grid is sheared).
pub fn qform_of(ras: &Matrix4<f64>) -> ([f64; 3], [f64; 3], f64) {
    let mut axes: Matrix3<f64> = ras.fixed_view::<3, 3>(0, 0).into_owned();
    let spacing = [0, 1, 2].map(|i| axes.column(i).norm());
    for (i, s) in spacing.iter().enumerate() {
        if *s > 0.0 {
            axes.column_mut(i).unscale_mut(*s);
        }
    }
    let qfac = if axes.determinant() < 0.0 { -1.0 } else { 1.0 };
    axes.column_mut(2).scale_mut(qfac);
    let svd = axes.svd(true, true);
    let rot = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => u * v_t,
        _ => Matrix3::identity(),
    };
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot));
    let q = if q.w < 0.0 {
        -q.into_inner()
    } else {
        q.into_inner()
    };
    ([q.i, q.j, q.k], spacing, qfac)
}

/// The NIfTI-1 bytes (header, extension flag, float32 voxels) of `volume`.
pub fn to_bytes(volume: &Volume) -> Vec<u8> {
    let ras = ras_lps_flip() * volume.lps_from_index();
    let (quatern, spacing, qfac) = qform_of(&ras);
    let mut h = vec![0u8; VOX_OFFSET];
    let put = |h: &mut Vec<u8>, at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
    put(&mut h, 0, &348i32.to_le_bytes());
    let [nx, ny, nz] = volume.dims();
    let dim = [3, nx, ny, nz, 1, 1, 1, 1].map(|d| d.min(i16::MAX as usize) as i16);
    for (i, d) in dim.iter().enumerate() {
        put(&mut h, 40 + 2 * i, &d.to_le_bytes());
    }
    put(&mut h, 70, &16i16.to_le_bytes()); // float32
    put(&mut h, 72, &32i16.to_le_bytes()); // bitpix
    let pixdim = [qfac, spacing[0], spacing[1], spacing[2], 1.0, 1.0, 1.0, 1.0];
    for (i, p) in pixdim.iter().enumerate() {
        put(&mut h, 76 + 4 * i, &(*p as f32).to_le_bytes());
    }
    put(&mut h, 108, &(VOX_OFFSET as f32).to_le_bytes());
    put(&mut h, 112, &1f32.to_le_bytes()); // scl_slope
    h[123] = 2 | 8; // mm, s
    put(&mut h, 148, b"otodrill");
    put(&mut h, 252, &1i16.to_le_bytes()); // qform_code scanner
    put(&mut h, 254, &1i16.to_le_bytes()); // sform_code scanner
    for i in 0..3 {
        put(&mut h, 256 + 4 * i, &(quatern[i] as f32).to_le_bytes());
        put(&mut h, 268 + 4 * i, &(ras[(i, 3)] as f32).to_le_bytes());
        for c in 0..4 {
            put(
                &mut h,
                280 + 16 * i + 4 * c,
                &(ras[(i, c)] as f32).to_le_bytes(),
            );
        }
    }
    put(&mut h, 344, b"n+1\0");
    h.extend_from_slice(&encode_f32_le(volume.voxels()));
    h
}

/// Writes `volume` as NIfTI-1; gzip-compressed when `path` ends in `.gz`.
pub fn write_nifti(path: &Path, volume: &Volume) -> Result<(), ImagingError> {
    if volume.dims().iter().any(|&d| d > i16::MAX as usize) {
        return Err(ImagingError::InvalidArgument(format!(
            "{}: NIfTI-1 holds at most 32767 voxels per axis, dims are {:?}",
            path.display(),
            volume.dims()
        )));
    }
    let gzip = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"));
    gz::write_file(path, &to_bytes(volume), gzip)
}
