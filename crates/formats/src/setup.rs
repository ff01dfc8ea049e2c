//! The results of the set-up steps as files: what `otodrill register` and `otodrill calibrate`
//! print, what `otodrill run` prints in its summary and reads back, so that any step can be
//! replaced by its file. Transforms are 4x4 row-major matrices under their `a_T_b` names; every
//! file carries `"schema_version": 1` (a file without one is read as version 1, as written
//! before the key existed).
//!
//! Reading validates what the quality gates read: residuals must be finite and not negative,
//! matrices rigid, a registration must predict the TRE somewhere.

use std::path::Path;

use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Cam, Ee, Img, Pat, Rob, Tcp, Tool};
use serde::{Deserialize, Serialize};

use crate::error::{FormatError, invalid, json_error, read_text};

/// The version of these files this build writes and reads.
pub const SCHEMA_VERSION: u32 = 1;

fn schema_version() -> u32 {
    SCHEMA_VERSION
}

/// A transform as its 4x4 row-major matrix, validated as rigid on reading.
mod rows {
    use otodrill_geometry::{Frame, Transform};
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer, A: Frame, B: Frame>(
        t: &Transform<A, B>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(&t.to_rows(), s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>, A: Frame, B: Frame>(
        d: D,
    ) -> Result<Transform<A, B>, D::Error> {
        let m = <[[f64; 4]; 4]>::deserialize(d)?;
        Transform::from_rows(&m).map_err(serde::de::Error::custom)
    }

    pub mod option {
        use super::*;

        pub fn serialize<S: Serializer, A: Frame, B: Frame>(
            t: &Option<Transform<A, B>>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            serde::Serialize::serialize(&t.map(|t| t.to_rows()), s)
        }

        pub fn deserialize<'de, D: Deserializer<'de>, A: Frame, B: Frame>(
            d: D,
        ) -> Result<Option<Transform<A, B>>, D::Error> {
            Option::<[[f64; 4]; 4]>::deserialize(d)?
                .map(|m| Transform::from_rows(&m).map_err(serde::de::Error::custom))
                .transpose()
        }
    }
}

/// A point-based registration: `img_T_pat` (`matrix`) with its residuals and the TRE it
/// predicts at the targets (Fitzpatrick 1998, eq. 46).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegistrationFile {
    #[serde(default = "schema_version")]
    pub schema_version: u32,
    #[serde(with = "rows")]
    pub matrix: Transform<Img, Pat>,
    pub fre_rms_mm: f64,
    #[serde(default)]
    pub residuals_mm: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fle_estimate_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fle_used_mm: Option<f64>,
    pub predicted_tre_rms_mm: Vec<f64>,
    pub n: usize,
    /// The fiducials' labels in the order registered, when known.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fiducials: Vec<String>,
}

/// How the drill's tip was calibrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DrillMethod {
    TwoBit,
    Detent,
}

/// The drill's calibration, `tool_T_tcp`, by the two-bit method (its length check) or the
/// detent (its tip pivot's RMS).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DrillFile {
    #[serde(default = "schema_version")]
    pub schema_version: u32,
    #[serde(rename = "tool_T_tcp", with = "rows")]
    pub tool_t_tcp: Transform<Tool, Tcp>,
    /// Two-bit: the measured minus the nominal distance of the balls, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_check_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ball_separation_mm: Option<f64>,
    /// Detent: the tip pivot's and the shaft pivot's RMS residual, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_rms_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shaft_rms_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detent_mismatch_mm: Option<f64>,
}

impl DrillFile {
    /// The method, from which residual the file has.
    pub fn method(&self) -> DrillMethod {
        match self.length_check_mm {
            Some(_) => DrillMethod::TwoBit,
            None => DrillMethod::Detent,
        }
    }

    /// The residual the quality gate reads: two-bit `|length_check_mm|`, detent `tip_rms_mm`.
    pub fn gated_residual_mm(&self) -> f64 {
        self.length_check_mm
            .map(f64::abs)
            .or(self.tip_rms_mm)
            .unwrap_or(f64::NAN)
    }
}

/// The hand-eye calibration: `ee_T_tool`, `cam_T_base` and, with the robot base's marker,
/// `rob_T_base`, with the loop residuals. `run` needs `rob_T_base` and its translation
/// residual; a file that gives only those (a base calibrated elsewhere) is read too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandEyeFile {
    #[serde(default = "schema_version")]
    pub schema_version: u32,
    #[serde(
        rename = "ee_T_tool",
        with = "rows::option",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub ee_t_tool: Option<Transform<Ee, Tool>>,
    #[serde(
        rename = "cam_T_base",
        with = "rows::option",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub cam_t_base: Option<Transform<Cam, Base>>,
    #[serde(
        rename = "rob_T_base",
        with = "rows::option",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub rob_t_base: Option<Transform<Rob, Base>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_residual_deg: Option<f64>,
    pub translation_residual_mm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refined: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n: Option<usize>,
}

/// A residual the gates read: finite and not negative.
fn residual(path: &Path, key: &str, v: f64) -> Result<(), FormatError> {
    match v.is_finite() && v >= 0.0 {
        true => Ok(()),
        false => Err(invalid(
            path,
            key,
            format!("{v} is not a residual (finite, not negative)"),
        )),
    }
}

fn version(path: &Path, v: u32) -> Result<(), FormatError> {
    match v {
        SCHEMA_VERSION => Ok(()),
        other => Err(invalid(
            path,
            "schema_version",
            format!("version {other} is not one this build reads ({SCHEMA_VERSION})"),
        )),
    }
}

impl RegistrationFile {
    pub fn validate(&self, path: &Path) -> Result<(), FormatError> {
        version(path, self.schema_version)?;
        residual(path, "fre_rms_mm", self.fre_rms_mm)?;
        for (k, r) in self.residuals_mm.iter().enumerate() {
            residual(path, &format!("residuals_mm[{k}]"), *r)?;
        }
        if self.predicted_tre_rms_mm.is_empty() {
            return Err(invalid(
                path,
                "predicted_tre_rms_mm",
                "no predicted TRE: run `otodrill register` with --target (the plan's targets)",
            ));
        }
        for (k, r) in self.predicted_tre_rms_mm.iter().enumerate() {
            residual(path, &format!("predicted_tre_rms_mm[{k}]"), *r)?;
        }
        Ok(())
    }

    /// The largest predicted TRE over the targets, mm (the gate's number).
    pub fn worst_predicted_tre_mm(&self) -> f64 {
        self.predicted_tre_rms_mm
            .iter()
            .copied()
            .fold(0.0, f64::max)
    }
}

impl DrillFile {
    pub fn validate(&self, path: &Path) -> Result<(), FormatError> {
        version(path, self.schema_version)?;
        match (self.length_check_mm, self.tip_rms_mm) {
            (Some(l), _) if !l.is_finite() => Err(invalid(path, "length_check_mm", "not finite")),
            (Some(_), _) => Ok(()),
            (None, Some(r)) => residual(path, "tip_rms_mm", r),
            (None, None) => Err(invalid(
                path,
                "tool_T_tcp",
                "without length_check_mm (two-bit) or tip_rms_mm (detent)",
            )),
        }
    }
}

impl HandEyeFile {
    pub fn validate(&self, path: &Path) -> Result<(), FormatError> {
        version(path, self.schema_version)?;
        if let Some(r) = self.rotation_residual_deg {
            residual(path, "rotation_residual_deg", r)?;
        }
        residual(
            path,
            "translation_residual_mm",
            self.translation_residual_mm,
        )
    }
}

/// Parses `text` (from `path`) as `T`.
fn parse<T: for<'de> Deserialize<'de>>(text: &str, path: &Path) -> Result<T, FormatError> {
    serde_json::from_str(text).map_err(|e| json_error(path, &e))
}

/// Reads a registration file and validates it.
pub fn read_registration(path: &Path) -> Result<RegistrationFile, FormatError> {
    let r: RegistrationFile = parse(&read_text(path)?, path)?;
    r.validate(path)?;
    Ok(r)
}

/// What one or more calibration files give: the drill's and the hand-eye calibration (each
/// file holds one object or an array of them; each result may come from one file only).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Calibrations {
    pub drill: Option<DrillFile>,
    pub hand_eye: Option<HandEyeFile>,
}

/// Reads calibration files (`otodrill calibrate two-bit`, `detent`, `hand-eye` outputs).
pub fn read_calibrations(paths: &[impl AsRef<Path>]) -> Result<Calibrations, FormatError> {
    let mut out = Calibrations::default();
    for path in paths {
        let path = path.as_ref();
        let v: serde_json::Value = parse(&read_text(path)?, path)?;
        let objects = match v {
            serde_json::Value::Array(a) => a,
            other => vec![other],
        };
        for (k, o) in objects.into_iter().enumerate() {
            let text = o.to_string();
            let at = |what: &str| format!("object {k}: {what}");
            if o.get("tool_T_tcp").is_some() {
                let d: DrillFile = parse(&text, path)?;
                d.validate(path)?;
                if out.drill.replace(d).is_some() {
                    return Err(invalid(
                        path,
                        at("tool_T_tcp"),
                        "two calibration files give tool_T_tcp",
                    ));
                }
            }
            if o.get("ee_T_tool").is_some() || o.get("rob_T_base").is_some() {
                let h: HandEyeFile = parse(&text, path)?;
                h.validate(path)?;
                if out.hand_eye.replace(h).is_some() {
                    return Err(invalid(
                        path,
                        at("rob_T_base"),
                        "two calibration files give the hand-eye calibration",
                    ));
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const REG: &str = r#"{"matrix": [[1,0,0,1],[0,1,0,2],[0,0,1,3],[0,0,0,1]],
        "fre_rms_mm": 0.2, "residuals_mm": [0.1, 0.2, 0.3], "predicted_tre_rms_mm": [0.4, 0.5],
        "n": 3}"#;

    #[test]
    fn a_registration_without_a_version_reads_as_version_one_and_writes_it() {
        let p = Path::new("reg.json");
        let r: RegistrationFile = parse(REG, p).unwrap();
        r.validate(p).unwrap();
        assert_eq!(r.schema_version, 1);
        assert_eq!(r.worst_predicted_tre_mm(), 0.5);
        let out = serde_json::to_value(&r).unwrap();
        assert_eq!(out["schema_version"], 1);
        assert_eq!(out["matrix"][0][3], 1.0);
    }

    #[test]
    fn negative_residuals_and_other_versions_are_refused() {
        let p = Path::new("reg.json");
        let bad = REG.replace("\"fre_rms_mm\": 0.2", "\"fre_rms_mm\": -1");
        let r: RegistrationFile = parse(&bad, p).unwrap();
        assert!(
            r.validate(p)
                .unwrap_err()
                .to_string()
                .contains("fre_rms_mm")
        );
        let v2 = REG.replace("\"n\": 3", "\"n\": 3, \"schema_version\": 2");
        let r: RegistrationFile = parse(&v2, p).unwrap();
        assert!(
            r.validate(p)
                .unwrap_err()
                .to_string()
                .contains("schema_version")
        );
    }

    #[test]
    fn a_matrix_that_is_not_rigid_is_refused_naming_the_file() {
        let p = Path::new("reg.json");
        let bad = REG.replace("[1,0,0,1]", "[2,0,0,1]");
        let e = parse::<RegistrationFile>(&bad, p).unwrap_err();
        assert!(e.to_string().starts_with("reg.json:"), "{e}");
    }
}
