//! Message bodies. Numbers big-endian; f32 on the wire, f64 here.

use nalgebra::{Isometry3, Matrix3, Translation3};
use otodrill_geometry::GeometryError;
use otodrill_geometry::pose::rotation_from_matrix;

use super::IgtlError;
use super::header::{be_u16, be_u32, fixed_str, push_fixed};

/// TRANSFORM: the upper 3x4 of the homogeneous matrix, column-major on the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransformBody {
    pub rotation: Matrix3<f64>,
    pub translation_mm: [f64; 3],
}

impl TransformBody {
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        Self {
            rotation: *iso.rotation.to_rotation_matrix().matrix(),
            translation_mm: [t.x, t.y, t.z],
        }
    }

    /// Refuses a block that is not a rotation within the geometry crate's tolerance.
    pub fn to_isometry(&self) -> Result<Isometry3<f64>, GeometryError> {
        let q = rotation_from_matrix(&self.rotation)?;
        let [x, y, z] = self.translation_mm;
        Ok(Isometry3::from_parts(Translation3::new(x, y, z), q))
    }
}

/// POSITION: position mm and quaternion, scalar first here (`ox, oy, oz, w` on the wire).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionBody {
    pub position_mm: [f64; 3],
    pub quaternion_wxyz: [f64; 4],
}

/// STATUS code (`status.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StatusCode(pub u16);

const STATUS_NAMES: [&str; 20] = [
    "invalid",
    "OK",
    "unknown error",
    "panic",
    "not found",
    "access denied",
    "busy",
    "timeout / connection lost",
    "overflow",
    "checksum error",
    "configuration error",
    "not enough resource",
    "unknown instruction",
    "not ready",
    "manual mode",
    "disabled",
    "not present",
    "unknown version",
    "hardware failure",
    "shutting down",
];

impl StatusCode {
    pub const OK: StatusCode = StatusCode(1);
    pub const NOT_FOUND: StatusCode = StatusCode(4);
    pub const DISABLED: StatusCode = StatusCode(15);

    pub fn name(self) -> &'static str {
        STATUS_NAMES
            .get(usize::from(self.0))
            .copied()
            .unwrap_or("device specific")
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusBody {
    pub code: StatusCode,
    pub subcode: i64,
    /// At most 20 bytes.
    pub error_name: String,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StringBody {
    /// IANA MIBenum, 3 = US-ASCII (default), 106 = UTF-8.
    pub encoding: u16,
    pub text: String,
}

/// One 136-byte POINT record.
#[derive(Debug, Clone, PartialEq)]
pub struct PointRecord {
    pub name: String,
    pub group: String,
    pub rgba: [u8; 4],
    pub position_mm: [f64; 3],
    pub diameter_mm: f64,
    pub owner: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum QueryKind {
    /// `GET_`: send one message.
    Get,
    /// `STT_`: start streaming.
    Start,
    /// `STP_`: stop streaming.
    Stop,
    /// `RTS_`: the answer to STT_/STP_.
    Ready,
}

const QUERY_PREFIXES: [(QueryKind, &str); 4] = [
    (QueryKind::Get, "GET_"),
    (QueryKind::Start, "STT_"),
    (QueryKind::Stop, "STP_"),
    (QueryKind::Ready, "RTS_"),
];

/// A query message: `GET_TRANS`, `STT_TDATA`, `RTS_TDATA`... (`query.md`). The body is kept raw
/// (STT_TDATA carries RESOL and COORD_NAME; RTS_ one status byte).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Query {
    pub kind: QueryKind,
    /// The type after the prefix as sent, e.g. `TRANS`.
    pub target: String,
    pub content: Vec<u8>,
}

impl Query {
    /// The full type the query is about: `GET_TRANS` and `GET_TRANSFOR` both mean TRANSFORM.
    pub fn target_type(&self) -> &str {
        match self.target.as_str() {
            "TRANS" | "TRANSFOR" => "TRANSFORM",
            t => t,
        }
    }

    /// RTS_ status: 0 success, 1 error.
    pub fn ready_status(&self) -> Option<u8> {
        (self.kind == QueryKind::Ready)
            .then(|| self.content.first().copied())
            .flatten()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Body {
    Transform(TransformBody),
    Position(PositionBody),
    Status(StatusBody),
    String(StringBody),
    Point(Vec<PointRecord>),
    Query(Query),
    /// A type this codec does not decode (IMAGE, TDATA, ...), kept raw.
    Other {
        type_name: String,
        content: Vec<u8>,
    },
}

fn f32s<const N: usize>(b: &[u8], what: &'static str) -> Result<[f64; N], IgtlError> {
    let mut out = [0.0; N];
    for (i, v) in out.iter_mut().enumerate() {
        let x = f32::from_bits(be_u32(b, 4 * i));
        if !x.is_finite() {
            return Err(IgtlError::NonFinite(what));
        }
        *v = f64::from(x);
    }
    Ok(out)
}

fn push_f32s(out: &mut Vec<u8>, values: &[f64], what: &'static str) -> Result<(), IgtlError> {
    for v in values {
        let x = *v as f32;
        if !x.is_finite() {
            return Err(IgtlError::NonFinite(what));
        }
        out.extend_from_slice(&x.to_be_bytes());
    }
    Ok(())
}

impl Body {
    pub(super) fn decode(type_name: &str, c: &[u8]) -> Result<Body, IgtlError> {
        let size = |t: &'static str| IgtlError::BodySize {
            type_name: t,
            size: c.len(),
        };
        if let Some((kind, p)) = QUERY_PREFIXES
            .iter()
            .find(|(_, p)| type_name.starts_with(p))
        {
            let target = type_name.get(p.len()..).unwrap_or("").to_owned();
            return Ok(Body::Query(Query {
                kind: *kind,
                target,
                content: c.to_vec(),
            }));
        }
        Ok(match type_name {
            "TRANSFORM" if c.len() == 48 => {
                let v: [f64; 12] = f32s(c, "TRANSFORM")?;
                let rotation = Matrix3::from_column_slice(v.get(..9).unwrap_or(&[0.0; 9]));
                Body::Transform(TransformBody {
                    rotation,
                    translation_mm: [v[9], v[10], v[11]],
                })
            }
            "TRANSFORM" => return Err(size("TRANSFORM")),
            "POSITION" => Body::Position(position(c).ok_or(size("POSITION"))??),
            "STATUS" => Body::Status(status(c).ok_or(size("STATUS"))??),
            "STRING" => Body::String(string(c)?),
            "POINT" if c.len() % 136 == 0 => {
                Body::Point(c.chunks_exact(136).map(point).collect::<Result<_, _>>()?)
            }
            "POINT" => return Err(size("POINT")),
            t => Body::Other {
                type_name: t.to_owned(),
                content: c.to_vec(),
            },
        })
    }

    /// Appends the content; returns the header TYPE.
    pub(super) fn encode(&self, out: &mut Vec<u8>) -> Result<String, IgtlError> {
        Ok(match self {
            Body::Transform(t) => {
                push_f32s(out, t.rotation.as_slice(), "TRANSFORM")?;
                push_f32s(out, &t.translation_mm, "TRANSFORM")?;
                "TRANSFORM".into()
            }
            Body::Position(p) => {
                let [w, x, y, z] = p.quaternion_wxyz;
                push_f32s(out, &p.position_mm, "POSITION")?;
                push_f32s(out, &[x, y, z, w], "POSITION")?;
                "POSITION".into()
            }
            Body::Status(s) => {
                out.extend_from_slice(&s.code.0.to_be_bytes());
                out.extend_from_slice(&s.subcode.to_be_bytes());
                push_fixed(out, &s.error_name, 20, "STATUS error name")?;
                if s.message.bytes().any(|b| b == 0) {
                    return Err(IgtlError::Garbage("NUL inside STATUS message"));
                }
                out.extend_from_slice(s.message.as_bytes());
                out.push(0);
                "STATUS".into()
            }
            Body::String(s) => {
                let n = u16::try_from(s.text.len()).map_err(|_| IgtlError::TooLong("STRING"))?;
                out.extend_from_slice(&s.encoding.to_be_bytes());
                out.extend_from_slice(&n.to_be_bytes());
                out.extend_from_slice(s.text.as_bytes());
                "STRING".into()
            }
            Body::Point(points) => {
                points.iter().try_for_each(|p| push_point(out, p))?;
                "POINT".into()
            }
            Body::Query(q) => {
                let prefix = QUERY_PREFIXES
                    .iter()
                    .find(|(k, _)| *k == q.kind)
                    .map_or("GET_", |p| p.1);
                out.extend_from_slice(&q.content);
                format!("{prefix}{}", q.target)
            }
            Body::Other { type_name, content } => {
                out.extend_from_slice(content);
                type_name.clone()
            }
        })
    }
}

/// 28 bytes (quaternion ox oy oz w) or 24 (ox oy oz; w = sqrt(1 - |v|^2) >= 0, rounded to f32).
/// `None`: size.
fn position(c: &[u8]) -> Option<Result<PositionBody, IgtlError>> {
    let v: [f64; 7] = match c.len() {
        28 => match f32s(c, "POSITION") {
            Ok(v) => v,
            Err(e) => return Some(Err(e)),
        },
        24 => match f32s::<6>(c, "POSITION") {
            Ok([a, b, d, x, y, z]) => [
                a,
                b,
                d,
                x,
                y,
                z,
                // As the 28-byte form would carry it (an f32), so that what is decoded
                // encodes and decodes back to itself.
                f64::from((1.0 - (x * x + y * y + z * z)).max(0.0).sqrt() as f32),
            ],
            Err(e) => return Some(Err(e)),
        },
        _ => return None,
    };
    let [px, py, pz, x, y, z, w] = v;
    Some(Ok(PositionBody {
        position_mm: [px, py, pz],
        quaternion_wxyz: [w, x, y, z],
    }))
}

fn status(c: &[u8]) -> Option<Result<StatusBody, IgtlError>> {
    let head = c.first_chunk::<30>()?;
    let code = StatusCode(be_u16(head, 0));
    let subcode = head
        .get(2..10)
        .and_then(|s| s.try_into().ok())
        .map_or(0, i64::from_be_bytes);
    let parsed =
        fixed_str(head.get(10..30).unwrap_or(&[]), "STATUS error name").and_then(|error_name| {
            let message = fixed_str(c.get(30..).unwrap_or(&[]), "STATUS message")?;
            Ok(StatusBody {
                code,
                subcode,
                error_name,
                message,
            })
        });
    Some(parsed)
}

fn string(c: &[u8]) -> Result<StringBody, IgtlError> {
    let size = IgtlError::BodySize {
        type_name: "STRING",
        size: c.len(),
    };
    if c.len() < 4 {
        return Err(size);
    }
    let n = usize::from(be_u16(c, 2));
    let bytes = c.get(4..).filter(|b| b.len() == n).ok_or(size)?;
    let text = String::from_utf8(bytes.to_vec()).map_err(|_| IgtlError::Garbage("STRING text"))?;
    Ok(StringBody {
        encoding: be_u16(c, 0),
        text,
    })
}

fn point(r: &[u8]) -> Result<PointRecord, IgtlError> {
    let field = |a: usize, b: usize| r.get(a..b).unwrap_or(&[]);
    let [x, y, z, diameter_mm] = f32s(field(100, 116), "POINT")?;
    let mut rgba = [0u8; 4];
    rgba.copy_from_slice(field(96, 100));
    Ok(PointRecord {
        name: fixed_str(field(0, 64), "POINT name")?,
        group: fixed_str(field(64, 96), "POINT group")?,
        rgba,
        position_mm: [x, y, z],
        diameter_mm,
        owner: fixed_str(field(116, 136), "POINT owner")?,
    })
}

fn push_point(out: &mut Vec<u8>, p: &PointRecord) -> Result<(), IgtlError> {
    push_fixed(out, &p.name, 64, "POINT name")?;
    push_fixed(out, &p.group, 32, "POINT group")?;
    out.extend_from_slice(&p.rgba);
    push_f32s(out, &p.position_mm, "POINT")?;
    push_f32s(out, &[p.diameter_mm], "POINT")?;
    push_fixed(out, &p.owner, 20, "POINT owner")
}
