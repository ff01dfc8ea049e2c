//! NDI tool-definition files (`.rom`, the "SROM image" a host uploads to a passive tool's port
//! handle with `PVWR`), as far as the workstation reads and writes them: the marker geometry.
//!
//! Layout (752 bytes, little-endian), as documented by the open readers of these files (the
//! tool converter of JHU's `sawNDITracker`, `rom_parser.py` of `rajkundu/rom-parser`):
//!
//! | bytes | content |
//! |---|---|
//! | 0..3 | `NDI` |
//! | 4..6 | checksum: the sum of bytes 6 to the end, modulo 2^16 |
//! | 28 | number of markers (at most [`MAX_MARKERS`]) |
//! | 72..312 | marker positions, mm, three `f32` each, in the tool's frame |
//! | 312..552 | marker normals, three `f32` each (written as the tool's +x for passive spheres) |
//!
//! Everything else NDI's tools keep there (part number, manufacturer, face and firing settings)
//! is written as zeros and not read: the simulated tracker identifies a tool by its markers.

/// The length of a tool-definition image, bytes.
pub const ROM_LEN: usize = 752;
/// The most markers an image holds.
pub const MAX_MARKERS: usize = 20;

const MAGIC: &[u8; 3] = b"NDI";
const COUNT_AT: usize = 28;
const MARKERS_AT: usize = 72;
const NORMALS_AT: usize = 312;

/// Why bytes are not a tool-definition image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RomError {
    #[error("{0} bytes, a tool definition has {ROM_LEN}")]
    Length(usize),
    #[error("no `NDI` signature")]
    Signature,
    #[error("checksum {stored:#06x}, the bytes sum to {computed:#06x}")]
    Checksum { stored: u16, computed: u16 },
    #[error("{0} markers, at most {MAX_MARKERS}")]
    Count(usize),
    #[error("marker {0} is not a finite position")]
    NotFinite(usize),
}

fn checksum(bytes: &[u8]) -> u16 {
    bytes[6..]
        .iter()
        .fold(0u16, |s, b| s.wrapping_add(u16::from(*b)))
}

fn f32_at(bytes: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}

/// The image of a passive tool with these markers (mm, tool frame).
pub fn encode_rom(markers: &[[f64; 3]]) -> Result<[u8; ROM_LEN], RomError> {
    if markers.len() > MAX_MARKERS {
        return Err(RomError::Count(markers.len()));
    }
    let mut b = [0u8; ROM_LEN];
    b[..3].copy_from_slice(MAGIC);
    b[COUNT_AT] = markers.len() as u8;
    for (k, m) in markers.iter().enumerate() {
        if !m.iter().all(|v| v.is_finite()) {
            return Err(RomError::NotFinite(k));
        }
        for (j, v) in m.iter().enumerate() {
            let at = MARKERS_AT + 12 * k + 4 * j;
            b[at..at + 4].copy_from_slice(&(*v as f32).to_le_bytes());
        }
        let at = NORMALS_AT + 12 * k;
        b[at..at + 4].copy_from_slice(&1f32.to_le_bytes());
    }
    let sum = checksum(&b);
    b[4..6].copy_from_slice(&sum.to_le_bytes());
    Ok(b)
}

/// The markers (mm, tool frame) of a tool-definition image. A host writes the image in
/// `PVWR` chunks of 64 bytes, so a device holds it padded to 768: bytes past [`ROM_LEN`] are
/// ignored.
pub fn decode_rom(bytes: &[u8]) -> Result<Vec<[f64; 3]>, RomError> {
    let Some(bytes) = bytes.get(..ROM_LEN) else {
        return Err(RomError::Length(bytes.len()));
    };
    if &bytes[..3] != MAGIC {
        return Err(RomError::Signature);
    }
    let stored = u16::from_le_bytes([bytes[4], bytes[5]]);
    let computed = checksum(bytes);
    if stored != computed {
        return Err(RomError::Checksum { stored, computed });
    }
    let n = usize::from(bytes[COUNT_AT]);
    if n > MAX_MARKERS {
        return Err(RomError::Count(n));
    }
    (0..n)
        .map(|k| {
            let m = [0, 1, 2].map(|j| f64::from(f32_at(bytes, MARKERS_AT + 12 * k + 4 * j)));
            match m.iter().all(|v| v.is_finite()) {
                true => Ok(m),
                false => Err(RomError::NotFinite(k)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOOL: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [0.0, 28.59, 41.02],
        [0.0, 0.0, 88.0],
        [0.0, -44.32, 40.45],
    ];

    #[test]
    fn an_image_round_trips_its_markers_to_float_precision() {
        let b = encode_rom(&TOOL).unwrap();
        assert_eq!(&b[..3], b"NDI");
        let m = decode_rom(&b).unwrap();
        assert_eq!(m.len(), 4);
        for (a, e) in m.iter().zip(&TOOL) {
            for j in 0..3 {
                assert!((a[j] - e[j]).abs() < 1e-5, "{a:?} vs {e:?}");
            }
        }
    }

    #[test]
    fn damaged_images_are_refused() {
        let b = encode_rom(&TOOL).unwrap();
        assert_eq!(decode_rom(&b[..700]), Err(RomError::Length(700)));
        let mut c = b;
        c[100] ^= 0x40;
        assert!(matches!(decode_rom(&c), Err(RomError::Checksum { .. })));
        let mut d = b;
        d[0] = b'X';
        assert_eq!(decode_rom(&d), Err(RomError::Signature));
        let mut e = b;
        e[COUNT_AT] = 21;
        let sum = checksum(&e);
        e[4..6].copy_from_slice(&sum.to_le_bytes());
        assert_eq!(decode_rom(&e), Err(RomError::Count(21)));
        assert_eq!(
            encode_rom(&[[f64::NAN, 0.0, 0.0]]),
            Err(RomError::NotFinite(0))
        );
    }
}
