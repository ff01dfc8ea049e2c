//! Label maps: which voxels belong to which named structure.
//!
//! Read from
//! - a 3D Slicer segmentation (`.seg.nrrd`): a 3-D label map whose header names each segment
//!   (`Segment<N>_Name`, `Segment<N>_LabelValue`, `Segment<N>_Layer`); segments that overlap
//!   sit in several layers of a 4-D file, which is refused with what to do;
//! - a NIfTI or NRRD label map with a name table beside it or given: 3D Slicer's colour table
//!   (`.ctbl`, or `.txt`: lines `value name r g b a`, `#` comments) or lines `value name`.
//!
//! Coordinates are LPS mm ([`Volume`]); label values are the voxels rounded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use otodrill_imaging::{Volume, nrrd, read_volume};

use crate::error::{PlanError, file_err};
use crate::structures::Structure;

/// A label map and its names.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelMap {
    pub volume: Volume,
    /// Label value to the name the file gives it.
    pub names: BTreeMap<u32, String>,
}

impl LabelMap {
    /// The label value of each structure the names recognise.
    pub fn structures(&self) -> BTreeMap<Structure, u32> {
        self.names
            .iter()
            .filter_map(|(v, n)| Structure::parse(n).map(|s| (s, *v)))
            .collect()
    }

    /// The names no structure recognises (shown to the user, never silently dropped).
    pub fn unrecognised(&self) -> Vec<&str> {
        self.names
            .values()
            .filter(|n| Structure::parse(n).is_none())
            .map(String::as_str)
            .collect()
    }

    /// The label value of `name` (a structure's or any label's, compared as structures are).
    pub fn value_of(&self, name: &str) -> Option<u32> {
        let key = crate::structures::normalise(name);
        self.names
            .iter()
            .find(|(_, n)| crate::structures::normalise(n) == key)
            .map(|(v, _)| *v)
    }

    /// The voxel value at a linear index as a label.
    pub fn label_at(&self, linear: usize) -> u32 {
        label_of(self.volume.voxels()[linear])
    }
}

/// A voxel's value as a label value (negative and non-finite values are background).
pub fn label_of(v: f32) -> u32 {
    if v.is_finite() && v > 0.0 {
        v.round() as u32
    } else {
        0
    }
}

/// Reads a label map: a `.seg.nrrd` with its segment names, or a NIfTI / NRRD label map with
/// the name table `names` (or, without one, a `.ctbl` or `.txt` of the same stem beside it).
pub fn read_labels(path: &Path, names: Option<&Path>) -> Result<LabelMap, PlanError> {
    let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let volume = read_volume(path).map_err(|e| match file_name.ends_with(".seg.nrrd") {
        true if e.to_string().contains("dimension 4") => file_err(
            path,
            "a segmentation with overlapping segments (several layers, a 4-D file): export \
             it as a label map (3D Slicer: Segmentations, Export to files, labelmap) and give \
             its colour table",
        ),
        _ => PlanError::Imaging(e),
    })?;
    let names = match (names, file_name.ends_with(".seg.nrrd")) {
        (Some(table), _) => read_name_table(table)?,
        (None, true) => segment_names(&nrrd::read_key_values(path)?, path)?,
        (None, false) => {
            let table = beside(path).ok_or_else(|| {
                file_err(
                    path,
                    "a label map needs a name table: give --label-names, or put a colour \
                     table (.ctbl or .txt, lines `value name`) of the same name beside it",
                )
            })?;
            read_name_table(&table)?
        }
    };
    let names: BTreeMap<u32, String> = names.into_iter().filter(|(v, _)| *v != 0).collect();
    if names.is_empty() {
        return Err(file_err(path, "its name table names no label"));
    }
    Ok(LabelMap { volume, names })
}

/// `<stem>.ctbl` or `<stem>.txt` beside a label map, `<stem>` its name without the volume's
/// extension.
fn beside(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?.to_str()?;
    let stem = [".nii.gz", ".nii", ".nrrd", ".nhdr"]
        .iter()
        .find_map(|e| name.strip_suffix(e))
        .unwrap_or(name);
    ["ctbl", "txt"]
        .iter()
        .map(|e| path.with_file_name(format!("{stem}.{e}")))
        .find(|p| p.is_file())
}

/// A colour table or `value name` lines: `#` comments, blank lines skipped; a name of several
/// words keeps them when four colour numbers follow it.
pub fn read_name_table(path: &Path) -> Result<BTreeMap<u32, String>, PlanError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e.to_string()))?;
    parse_name_table(&text).map_err(|m| file_err(path, m))
}

pub fn parse_name_table(text: &str) -> Result<BTreeMap<u32, String>, String> {
    let mut names = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let bad = || format!("line {}: {line:?} is not `value name [r g b a]`", n + 1);
        let value: u32 = words[0].parse().map_err(|_| bad())?;
        let colour = words.len() >= 6
            && words[words.len() - 4..]
                .iter()
                .all(|w| w.parse::<f64>().is_ok());
        let name = match colour {
            true => words[1..words.len() - 4].join(" "),
            false => words[1..].join(" "),
        };
        if name.is_empty() {
            return Err(bad());
        }
        if names.insert(value, name).is_some() {
            return Err(format!("line {}: label {value} is named twice", n + 1));
        }
    }
    Ok(names)
}

/// The segments of a `.seg.nrrd` header: `Segment<N>_Name` with `Segment<N>_LabelValue` (3D
/// Slicer 4.11 and later; `N + 1` without it), all in layer 0.
fn segment_names(kv: &[(String, String)], path: &Path) -> Result<BTreeMap<u32, String>, PlanError> {
    let get = |k: String| {
        kv.iter()
            .find(|(key, _)| *key == k)
            .map(|(_, v)| v.as_str())
    };
    let mut names = BTreeMap::new();
    for n in 0.. {
        let Some(name) = get(format!("Segment{n}_Name")) else {
            break;
        };
        if let Some(layer) = get(format!("Segment{n}_Layer"))
            && layer.trim() != "0"
        {
            return Err(file_err(
                path,
                format!("segment {name:?} is in layer {layer}: overlapping segments are not read"),
            ));
        }
        let value = match get(format!("Segment{n}_LabelValue")) {
            Some(v) => v
                .trim()
                .parse::<u32>()
                .map_err(|_| file_err(path, format!("segment {name:?}: label value {v:?}")))?,
            None => n + 1,
        };
        names.insert(value, name.to_string());
    }
    if names.is_empty() {
        return Err(file_err(
            path,
            "no Segment0_Name in its header: not a 3D Slicer segmentation",
        ));
    }
    Ok(names)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_tables_and_plain_lines_give_the_names() {
        let t = "# Slicer colour table\n0 Background 0 0 0 0\n1 Facial nerve 255 255 0 255\n\
                 2 chorda_tympani 0 255 0 255\n7 dura\n";
        let n = parse_name_table(t).unwrap();
        assert_eq!(n[&1], "Facial nerve");
        assert_eq!(n[&2], "chorda_tympani");
        assert_eq!(n[&7], "dura");
        assert!(parse_name_table("x Facial").is_err());
        assert!(parse_name_table("1 a\n1 b").unwrap_err().contains("twice"));
    }

    #[test]
    fn segment_headers_give_values_and_refuse_other_layers() {
        let kv = |pairs: &[(&str, &str)]| -> Vec<(String, String)> {
            pairs
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect()
        };
        let p = Path::new("x.seg.nrrd");
        let n = segment_names(
            &kv(&[
                ("Segment0_Name", "Facial nerve"),
                ("Segment0_LabelValue", "3"),
                ("Segment0_Layer", "0"),
                ("Segment1_Name", "Chorda tympani"),
            ]),
            p,
        )
        .unwrap();
        assert_eq!(n[&3], "Facial nerve");
        assert_eq!(n[&2], "Chorda tympani");
        let e = segment_names(&kv(&[("Segment0_Name", "a"), ("Segment0_Layer", "1")]), p);
        assert!(e.unwrap_err().to_string().contains("layer 1"));
        assert!(segment_names(&[], p).is_err());
    }
}
