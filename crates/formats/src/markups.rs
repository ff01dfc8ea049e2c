//! 3D Slicer markups JSON (`*.mrk.json`), schema
//! [`MARKUPS_SCHEMA`](https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json).
//!
//! Read: every markup's `coordinateSystem` is honoured (`"LPS"`, `"RAS"`, absent = LPS, and the
//! legacy numbers 0 = RAS, 1 = LPS of Slicer's `vtkMRMLStorageNode::CoordinateSystemType`), and
//! `coordinateUnits` `"mm"` (default) or `"um"`; positions come out in LPS millimetres. Fields
//! otodrill does not use (display, measurements, ...) are ignored.
//!
//! Write: always `"coordinateSystem": "LPS"`, `"coordinateUnits": "mm"` and the `@schema` URL.
//!
//! Two uses in otodrill:
//! - fiducials: one `"Fiducial"` markup (a point list); see [`read_fiducials`];
//! - plans: one `"Line"` markup per trajectory, point 0 the entry, point 1 the target, the
//!   markup's `name` the trajectory's label (paper sec. 4.1); see [`read_plan`].

use std::path::Path;

use otodrill_geometry::Point3;
use serde::{Deserialize, Serialize};

use crate::error::{FormatError, NO_FILE, invalid, json_error, read_text, unwritable, write_text};

/// The `@schema` URL written into every markups file.
pub const MARKUPS_SCHEMA: &str = "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#";

/// The markup types of the schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum MarkupType {
    Fiducial,
    Line,
    Angle,
    Curve,
    ClosedCurve,
    Plane,
    #[serde(rename = "ROI")]
    Roi,
}

impl MarkupType {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Fiducial => "Fiducial",
            Self::Line => "Line",
            Self::Angle => "Angle",
            Self::Curve => "Curve",
            Self::ClosedCurve => "ClosedCurve",
            Self::Plane => "Plane",
            Self::Roi => "ROI",
        }
    }
}

/// `positionStatus` of a control point. Only `Defined` points have a usable position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PositionStatus {
    #[default]
    Defined,
    Preview,
    Undefined,
    /// Written by newer Slicer versions for a point the user skipped.
    Missing,
}

/// One control point, position in LPS millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlPoint {
    pub id: String,
    pub label: String,
    /// `None` when the file has no position for it.
    pub position_lps_mm: Option<Point3<f64>>,
    /// The 3x3 orientation as stored by Slicer (row-major; column `i` is the point's axis `i`),
    /// converted to LPS like the position.
    pub orientation: Option<[f64; 9]>,
    pub status: PositionStatus,
}

impl ControlPoint {
    /// A defined point with the given label.
    pub fn defined(id: impl Into<String>, label: impl Into<String>, p: Point3<f64>) -> Self {
        Self {
            id: id.into(),
            label: label.into(),
            position_lps_mm: Some(p),
            orientation: None,
            status: PositionStatus::Defined,
        }
    }

    /// The position if the point is `defined` and has one.
    pub fn defined_position(&self) -> Option<Point3<f64>> {
        match self.status {
            PositionStatus::Defined => self.position_lps_mm,
            _ => None,
        }
    }
}

/// One markup: its type, name and control points (LPS mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Markup {
    pub kind: MarkupType,
    pub name: String,
    pub control_points: Vec<ControlPoint>,
}

/// A labelled point of a fiducial list.
#[derive(Debug, Clone, PartialEq)]
pub struct Fiducial {
    pub label: String,
    pub position_lps_mm: Point3<f64>,
}

/// A planned drill trajectory in image space (paper sec. 4.1: entry on the skull, target at the
/// end of the canal).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub label: String,
    pub entry_lps_mm: Point3<f64>,
    pub target_lps_mm: Point3<f64>,
}

// ---- the file as serde sees it ------------------------------------------------------------

#[derive(Deserialize)]
struct FileIn {
    #[serde(default)]
    markups: Option<Vec<MarkupIn>>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct MarkupIn {
    #[serde(rename = "type")]
    kind: MarkupType,
    #[serde(default)]
    name: String,
    #[serde(default)]
    coordinate_system: Option<serde_json::Value>,
    #[serde(default)]
    coordinate_units: Option<serde_json::Value>,
    #[serde(default)]
    control_points: Vec<PointIn>,
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct PointIn {
    #[serde(default)]
    id: String,
    #[serde(default)]
    label: String,
    #[serde(default)]
    position: Option<Vec<f64>>,
    #[serde(default)]
    orientation: Option<Vec<f64>>,
    #[serde(default)]
    position_status: PositionStatus,
}

#[derive(Serialize)]
struct FileOut<'a> {
    #[serde(rename = "@schema")]
    schema: &'static str,
    markups: Vec<MarkupOut<'a>>,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct MarkupOut<'a> {
    #[serde(rename = "type")]
    kind: MarkupType,
    name: &'a str,
    coordinate_system: &'static str,
    coordinate_units: &'static str,
    control_points: Vec<PointOut<'a>>,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct PointOut<'a> {
    id: &'a str,
    label: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    position: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    orientation: Option<[f64; 9]>,
    position_status: PositionStatus,
}

// ---- coordinate systems -------------------------------------------------------------------

/// Anatomical convention of a markup's coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoordinateSystem {
    Lps,
    Ras,
}

impl CoordinateSystem {
    /// `coordinateSystem` as found in a file: "LPS" / "RAS", or Slicer's legacy numbers
    /// 0 = RAS and 1 = LPS (as a number or a string); `None` (absent) is LPS, the schema default.
    pub fn from_json(v: Option<&serde_json::Value>) -> Result<Self, String> {
        use serde_json::Value;
        match v {
            None | Some(Value::Null) => Ok(Self::Lps),
            Some(Value::String(s)) => match s.as_str() {
                "LPS" | "1" => Ok(Self::Lps),
                "RAS" | "0" => Ok(Self::Ras),
                other => Err(format!(
                    "coordinateSystem {other:?} is not one of \"LPS\", \"RAS\" (or legacy 0 = RAS, 1 = LPS)"
                )),
            },
            Some(Value::Number(n)) => match n.as_u64() {
                Some(0) => Ok(Self::Ras),
                Some(1) => Ok(Self::Lps),
                _ => Err(format!(
                    "coordinateSystem {n} is not a legacy code (0 = RAS, 1 = LPS)"
                )),
            },
            Some(other) => Err(format!(
                "coordinateSystem {other} is neither a string nor 0 / 1"
            )),
        }
    }

    /// The same point in LPS: RAS negates x and y.
    pub fn to_lps(self, p: [f64; 3]) -> [f64; 3] {
        match self {
            Self::Lps => p,
            Self::Ras => [-p[0], -p[1], p[2]],
        }
    }

    /// A row-major 3x3 orientation in LPS: RAS rows 0 and 1 are negated (D·M with D = diag(-1, -1, 1)).
    fn orientation_to_lps(self, m: [f64; 9]) -> [f64; 9] {
        match self {
            Self::Lps => m,
            Self::Ras => {
                let mut o = m;
                for v in &mut o[..6] {
                    *v = -*v;
                }
                o
            }
        }
    }
}

/// Millimetres per file unit for `coordinateUnits` ("mm" default, "um", or the
/// `["mm", "UCUM", "millimeter"]` code triple).
fn mm_per_unit(v: Option<&serde_json::Value>) -> Result<f64, String> {
    use serde_json::Value;
    let code = match v {
        None | Some(Value::Null) => return Ok(1.0),
        Some(Value::String(s)) => s.as_str(),
        Some(Value::Array(a)) => a.first().and_then(Value::as_str).unwrap_or(""),
        Some(other) => return Err(format!("coordinateUnits {other} is not a unit")),
    };
    match code {
        "mm" => Ok(1.0),
        "um" => Ok(1e-3),
        other => Err(format!("coordinateUnits {other:?} is not \"mm\" or \"um\"")),
    }
}

// ---- reading ------------------------------------------------------------------------------

/// Parses markups JSON text; `origin` names it in errors.
pub fn parse_markups(text: &str, origin: &Path) -> Result<Vec<Markup>, FormatError> {
    let file: FileIn = serde_json::from_str(text).map_err(|e| json_error(origin, &e))?;
    let Some(markups) = file.markups else {
        return Err(invalid(
            origin,
            "top level",
            "no \"markups\" array: not a 3D Slicer markups file",
        ));
    };
    markups
        .into_iter()
        .enumerate()
        .map(|(i, m)| convert_markup(m, i, origin))
        .collect()
}

fn convert_markup(m: MarkupIn, index: usize, origin: &Path) -> Result<Markup, FormatError> {
    let at = format!("markup {index} ({:?})", m.name);
    let system = CoordinateSystem::from_json(m.coordinate_system.as_ref())
        .map_err(|e| invalid(origin, &at, e))?;
    let scale = mm_per_unit(m.coordinate_units.as_ref()).map_err(|e| invalid(origin, &at, e))?;
    let control_points = m
        .control_points
        .into_iter()
        .enumerate()
        .map(|(j, p)| {
            let at = format!("{at}, control point {j} ({:?})", p.label);
            let position = match p.position {
                None => None,
                Some(v) => {
                    let [x, y, z] = three_finite(&v).map_err(|e| invalid(origin, &at, e))?;
                    let [x, y, z] = system.to_lps([x * scale, y * scale, z * scale]);
                    Some(Point3::new(x, y, z))
                }
            };
            let orientation = match p.orientation {
                None => None,
                Some(v) => {
                    let m: [f64; 9] = v.as_slice().try_into().map_err(|_| {
                        invalid(
                            origin,
                            &at,
                            format!("orientation has {} numbers, expected 9", v.len()),
                        )
                    })?;
                    if m.iter().any(|x| !x.is_finite()) {
                        return Err(invalid(origin, &at, "orientation has a non-finite number"));
                    }
                    Some(system.orientation_to_lps(m))
                }
            };
            if p.position_status == PositionStatus::Defined && position.is_none() {
                return Err(invalid(
                    origin,
                    &at,
                    "positionStatus is \"defined\" but there is no position",
                ));
            }
            Ok(ControlPoint {
                id: p.id,
                label: p.label,
                position_lps_mm: position,
                orientation,
                status: p.position_status,
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(Markup {
        kind: m.kind,
        name: m.name,
        control_points,
    })
}

/// Three finite numbers, or a message saying what is wrong.
pub(crate) fn three_finite(v: &[f64]) -> Result<[f64; 3], String> {
    let p: [f64; 3] = v
        .try_into()
        .map_err(|_| format!("position has {} numbers, expected 3 (x, y, z)", v.len()))?;
    crate::in_reach(&p, "position")?;
    Ok(p)
}

/// Reads a markups file.
pub fn read_markups(path: &Path) -> Result<Vec<Markup>, FormatError> {
    parse_markups(&read_text(path)?, path)
}

/// The defined points of every `"Fiducial"` markup, in file order. A point that is not
/// `defined` (e.g. skipped while placing) is an error, since fiducials pair up by order.
pub fn fiducials_of(markups: &[Markup], origin: &Path) -> Result<Vec<Fiducial>, FormatError> {
    let lists: Vec<&Markup> = markups
        .iter()
        .filter(|m| m.kind == MarkupType::Fiducial)
        .collect();
    if lists.is_empty() {
        let found: Vec<&str> = markups.iter().map(|m| m.kind.as_str()).collect();
        return Err(invalid(
            origin,
            "markups",
            format!("no \"Fiducial\" markup (found: {found:?}); save the point list from Slicer"),
        ));
    }
    let mut out = Vec::new();
    for m in lists {
        for (j, p) in m.control_points.iter().enumerate() {
            let Some(position) = p.defined_position() else {
                return Err(invalid(
                    origin,
                    format!("markup {:?}, control point {j} ({:?})", m.name, p.label),
                    format!(
                        "positionStatus is {:?}: place the point in Slicer or delete it",
                        p.status
                    ),
                ));
            };
            out.push(Fiducial {
                label: p.label.clone(),
                position_lps_mm: position,
            });
        }
    }
    Ok(out)
}

/// Reads the fiducials of a markups file (see [`fiducials_of`]).
pub fn read_fiducials(path: &Path) -> Result<Vec<Fiducial>, FormatError> {
    fiducials_of(&read_markups(path)?, path)
}

/// The trajectories of every `"Line"` markup; each needs exactly two defined points
/// (entry, target). Other markup types are ignored.
pub fn plan_of(markups: &[Markup], origin: &Path) -> Result<Vec<Trajectory>, FormatError> {
    let mut out = Vec::new();
    for (i, m) in markups.iter().enumerate() {
        if m.kind != MarkupType::Line {
            continue;
        }
        let at = format!("markup {i} ({:?})", m.name);
        let points: Vec<Option<Point3<f64>>> = m
            .control_points
            .iter()
            .map(ControlPoint::defined_position)
            .collect();
        match points.as_slice() {
            [Some(entry), Some(target)] => out.push(Trajectory {
                label: m.name.clone(),
                entry_lps_mm: *entry,
                target_lps_mm: *target,
            }),
            [_, _] => {
                return Err(invalid(origin, at, "entry or target point is not defined"));
            }
            other => {
                return Err(invalid(
                    origin,
                    at,
                    format!(
                        "a Line needs 2 control points (entry, target), found {}",
                        other.len()
                    ),
                ));
            }
        }
    }
    if out.is_empty() {
        return Err(invalid(
            origin,
            "markups",
            "no \"Line\" markup: a plan has one Line per trajectory",
        ));
    }
    Ok(out)
}

/// Reads a plan: one trajectory per `"Line"` markup.
pub fn read_plan(path: &Path) -> Result<Vec<Trajectory>, FormatError> {
    plan_of(&read_markups(path)?, path)
}

// ---- writing ------------------------------------------------------------------------------

/// Markups JSON (pretty-printed) for `markups`, always in LPS millimetres.
pub fn markups_to_string(markups: &[Markup]) -> Result<String, FormatError> {
    let mut out = Vec::with_capacity(markups.len());
    for m in markups {
        let mut points = Vec::with_capacity(m.control_points.len());
        for p in &m.control_points {
            let position = p.position_lps_mm.map(|q| [q.x, q.y, q.z]);
            let finite = position
                .iter()
                .flatten()
                .chain(p.orientation.iter().flatten());
            if finite.clone().any(|v| !v.is_finite()) {
                return Err(unwritable(
                    format!("markup {:?} point {:?}", m.name, p.label),
                    "non-finite coordinate (JSON has no NaN or infinity)",
                ));
            }
            points.push(PointOut {
                id: &p.id,
                label: &p.label,
                position,
                orientation: p.orientation,
                position_status: p.status,
            });
        }
        out.push(MarkupOut {
            kind: m.kind,
            name: &m.name,
            coordinate_system: "LPS",
            coordinate_units: "mm",
            control_points: points,
        });
    }
    let file = FileOut {
        schema: MARKUPS_SCHEMA,
        markups: out,
    };
    serde_json::to_string_pretty(&file).map_err(|e| unwritable("markups", e))
}

/// Writes `markups` to `path`.
pub fn write_markups(path: &Path, markups: &[Markup]) -> Result<(), FormatError> {
    write_text(path, &markups_to_string(markups)?)
}

/// One `"Fiducial"` markup named `name` holding `points` (ids "1", "2", ...).
pub fn fiducial_markup(name: &str, points: &[Fiducial]) -> Markup {
    Markup {
        kind: MarkupType::Fiducial,
        name: name.to_string(),
        control_points: points
            .iter()
            .enumerate()
            .map(|(i, f)| ControlPoint::defined((i + 1).to_string(), &f.label, f.position_lps_mm))
            .collect(),
    }
}

/// One `"Line"` markup per trajectory, named by its label.
pub fn plan_markups(plan: &[Trajectory]) -> Vec<Markup> {
    plan.iter()
        .map(|t| Markup {
            kind: MarkupType::Line,
            name: t.label.clone(),
            control_points: vec![
                ControlPoint::defined("1", "entry", t.entry_lps_mm),
                ControlPoint::defined("2", "target", t.target_lps_mm),
            ],
        })
        .collect()
}

/// Writes a fiducial list as one `"Fiducial"` markup.
pub fn write_fiducials(path: &Path, name: &str, points: &[Fiducial]) -> Result<(), FormatError> {
    write_markups(path, &[fiducial_markup(name, points)])
}

/// Writes a plan file: one `"Line"` markup per trajectory.
pub fn write_plan(path: &Path, plan: &[Trajectory]) -> Result<(), FormatError> {
    write_markups(path, &plan_markups(plan))
}

/// Parses a plan from text (see [`plan_of`]).
pub fn parse_plan(text: &str) -> Result<Vec<Trajectory>, FormatError> {
    let origin = Path::new(NO_FILE);
    plan_of(&parse_markups(text, origin)?, origin)
}
