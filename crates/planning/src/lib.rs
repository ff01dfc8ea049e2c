//! Planning the channel (beyond the paper, which plans by hand, sec. 4.1): the straight line
//! from the skull's surface to an inner-ear target that keeps the most clearance to the
//! structures it passes, with each structure's margin made of the drill's radius, the
//! predicted 99.9 % radius of the positioning error at that depth (sec. 7: "the 99 per cent
//! confidence radius was used for planning") and a clinical minimum.
//!
//! | module | what |
//! |---|---|
//! | [`structures`] | the named structures, how names match, their clinical minima |
//! | [`labels`] | label maps: `.seg.nrrd`, NIfTI / NRRD with a colour table |
//! | [`distance`] | each structure's exact, capped Euclidean distance field |
//! | [`surface`] | where a line from the target leaves the skull |
//! | [`margin`] | the predicted error along a channel (the session's prediction, or fixed) |
//! | [`search`] | the grid of directions, the score, the refinement, the runners-up |
//! | [`record`] | the plan's clearance record, beside the plan, and its check before a run |
//! | [`figure`] | the structures and the channel in planes along and across it |
//!
//! docs/planning.md describes the method, its sources and its limits.

pub mod distance;
pub mod error;
pub mod figure;
pub mod labels;
pub mod margin;
pub mod record;
pub mod search;
pub mod structures;
pub mod surface;

use nalgebra::Point3;
use otodrill_imaging::Volume;

pub use error::PlanError;
pub use labels::{LabelMap, read_labels};
pub use record::PlanRecord;
pub use search::{Line, SearchOptions};
pub use structures::Structure;

use distance::{DistanceField, check_orthogonal, label_boxes};
use margin::ErrorModel;
use search::{EntryRegion, Scene};

/// Distances beyond this do not limit a plan, mm: the fields stop there.
pub const DISTANCE_CAP_MM: f64 = 6.0;

/// The target: a point (LPS mm) or a label's centroid.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    Point(Point3<f64>),
    Label(String),
}

/// A plan: its record and what it was made from.
#[derive(Debug, Clone)]
pub struct Plan {
    pub record: PlanRecord,
    pub target: Point3<f64>,
    /// The best line first, then the runners-up.
    pub lines: Vec<Line>,
    pub fields: Vec<DistanceField>,
    /// Critical structures the label map does not name.
    pub missing: Vec<Structure>,
    /// Directions the grid scored.
    pub directions: usize,
}

impl Plan {
    /// Writes the plan (`out`, a 3D Slicer markups file with one Line), its record beside it
    /// ([`record::record_path`]) and the figure (`<plan>.png` / `.svg`, across the channel where
    /// the limiting structure comes closest); returns the record's and the figure's paths.
    pub fn write(
        &self,
        out: &std::path::Path,
        ct: &Volume,
        labels: &LabelMap,
    ) -> Result<(std::path::PathBuf, [std::path::PathBuf; 2]), PlanError> {
        let r = &self.record;
        let entry = Point3::from(r.entry_lps_mm);
        let trajectory = otodrill_formats::markups::Trajectory {
            label: "plan".into(),
            entry_lps_mm: entry,
            target_lps_mm: self.target,
        };
        otodrill_formats::markups::write_plan(out, &[trajectory])
            .map_err(|e| error::file_err(out, e.to_string()))?;
        let record = record::record_path(out);
        record::write_record(&record, r)?;
        let across = r
            .structures
            .get(&r.limiting_structure)
            .map_or(0.5 * r.depth_mm, |s| s.at_depth_mm);
        let stem = record::plan_stem(out);
        let figures = figure::write(
            &stem,
            ct,
            labels,
            &entry,
            &self.target,
            r.drill_diameter_mm,
            across,
        )?;
        Ok((record, figures))
    }
}

/// What to plan in and how.
pub struct Request<'a> {
    pub ct: &'a Volume,
    pub labels: &'a LabelMap,
    pub target: Target,
    pub entry_region: Option<String>,
    pub options: SearchOptions,
    pub error: &'a dyn ErrorModel,
}

/// The centroid of label `value`'s voxels, LPS mm.
fn centroid(labels: &Volume, value: u32) -> Option<Point3<f64>> {
    let [nx, ny, _] = labels.dims();
    let (mut sum, mut n) = (nalgebra::Vector3::zeros(), 0usize);
    for (l, v) in labels.voxels().iter().enumerate() {
        if labels::label_of(*v) == value {
            let ijk = Point3::new(
                (l % nx) as f64,
                ((l / nx) % ny) as f64,
                (l / (nx * ny)) as f64,
            );
            sum += labels.index_to_lps(&ijk).coords;
            n += 1;
        }
    }
    (n > 0).then(|| Point3::from(sum / n as f64))
}

fn value_of(labels: &LabelMap, name: &str, what: &str) -> Result<u32, PlanError> {
    labels.value_of(name).ok_or_else(|| {
        PlanError::Input(format!(
            "{what} {name:?} is not in the label map (it names {})",
            labels
                .names
                .values()
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })
}

/// The distance field of each critical structure the map names, computed on the machine's
/// cores side by side.
pub fn fields(
    labels: &LabelMap,
    cap_mm: f64,
) -> Result<(Vec<DistanceField>, Vec<Structure>), PlanError> {
    check_orthogonal(&labels.volume)?;
    let boxes = label_boxes(&labels.volume);
    let named = labels.structures();
    let wanted: Vec<(Structure, u32)> = Structure::CRITICAL
        .iter()
        .filter_map(|s| named.get(s).map(|v| (*s, *v)))
        .filter(|(_, v)| boxes.contains_key(v))
        .collect();
    let missing = Structure::CRITICAL
        .iter()
        .filter(|s| !wanted.iter().any(|(w, _)| w == *s))
        .copied()
        .collect();
    if wanted.is_empty() {
        return Err(PlanError::Input(format!(
            "the label map has none of the structures to keep clear of ({})",
            Structure::CRITICAL.map(Structure::name).join(", ")
        )));
    }
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(wanted.len());
    let volume = &labels.volume;
    let mut out: Vec<Option<DistanceField>> = vec![None; wanted.len()];
    std::thread::scope(|scope| {
        for (t, chunk) in out.chunks_mut(wanted.len().div_ceil(threads)).enumerate() {
            let start = t * wanted.len().div_ceil(threads);
            let wanted = &wanted;
            let boxes = &boxes;
            scope.spawn(move || {
                for (k, slot) in chunk.iter_mut().enumerate() {
                    let (s, v) = wanted[start + k];
                    *slot = Some(DistanceField::new(volume, s, v, boxes[&v], cap_mm));
                }
            });
        }
    });
    Ok((out.into_iter().flatten().collect(), missing))
}

/// The centroid of the label named `name`, LPS mm.
pub fn label_centroid(labels: &LabelMap, name: &str) -> Result<Point3<f64>, PlanError> {
    let v = value_of(labels, name, "the label")?;
    centroid(&labels.volume, v)
        .ok_or_else(|| PlanError::Input(format!("the label {name:?} has no voxel")))
}

/// Plans: the fields, the target, the search, the record. `progress(done, total)` counts the
/// grid's directions.
pub fn plan(r: &Request, progress: &dyn Fn(usize, usize)) -> Result<Plan, PlanError> {
    let o = &r.options;
    if !(o.drill_diameter_mm > 0.0 && o.drill_diameter_mm < 20.0) {
        return Err(PlanError::Input(format!(
            "the drill's diameter must be in (0, 20) mm, got {}",
            o.drill_diameter_mm
        )));
    }
    let target = match &r.target {
        Target::Point(p) => *p,
        Target::Label(name) => label_centroid(r.labels, name)?,
    };
    let region = match &r.entry_region {
        Some(name) => Some(EntryRegion {
            labels: &r.labels.volume,
            value: value_of(r.labels, name, "the entry region")?,
        }),
        None => None,
    };
    let (fields, missing) = fields(r.labels, DISTANCE_CAP_MM)?;
    let scene = Scene {
        ct: r.ct,
        fields: &fields,
        target,
        entry_region: region,
        error: r.error,
        options: o.clone(),
    };
    let (lines, directions) = scene.search(progress)?;
    let mut record = PlanRecord::of(
        &target,
        &lines,
        &fields,
        o.drill_diameter_mm,
        r.error.source(),
        o.sample_mm,
    );
    record.missing_structures = missing.iter().map(|s| s.name().to_string()).collect();
    Ok(Plan {
        record,
        target,
        lines,
        fields,
        missing,
        directions,
    })
}
