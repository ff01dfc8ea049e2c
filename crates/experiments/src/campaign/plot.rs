//! The campaign's figure: per fault kind, every stop's latency from the start of the stopping
//! check's evidence, every run's largest distance from its clean twin's path, and its largest
//! true distance from the planned line (both with the corridor).

use std::path::{Path, PathBuf};

use otodrill_report::figure::{PlotError, save};
use otodrill_report::strip::{Strip, StripPlot};

use super::CampaignReport;

/// Writes `<stem>.png` and `<stem>.svg`; `corridor_mm` is the supervisor's corridor.
pub fn write(r: &CampaignReport, corridor_mm: f64, stem: &Path) -> Result<[PathBuf; 2], PlotError> {
    let kinds: Vec<String> = r.by_kind.keys().cloned().collect();
    let latency: Vec<Vec<f64>> = r
        .by_kind
        .values()
        .map(|k| k.latencies.iter().map(|c| *c as f64).collect())
        .collect();
    let lateral: Vec<Vec<f64>> = r.by_kind.values().map(|k| k.laterals.clone()).collect();
    let excursion: Vec<Vec<f64>> = r.by_kind.values().map(|k| k.excursions.clone()).collect();
    let plot = StripPlot {
        title: format!(
            "Fault campaign: {} faulted and {} clean runs",
            r.runs, r.clean_runs
        ),
        categories: kinds,
        strips: vec![
            Strip {
                caption: "Cycles from the stopping check's evidence to the stop".into(),
                y_label: "cycles".into(),
                values: latency,
                limit: None,
                references: Vec::new(),
            },
            Strip {
                caption: "Largest distance of the true tip from its clean twin's path".into(),
                y_label: "mm".into(),
                values: excursion,
                limit: Some((corridor_mm, format!("corridor {corridor_mm} mm"))),
                references: Vec::new(),
            },
            Strip {
                caption: "Largest true distance of the tip from the planned line".into(),
                y_label: "mm".into(),
                values: lateral,
                limit: Some((corridor_mm, format!("corridor {corridor_mm} mm"))),
                references: Vec::new(),
            },
        ],
        strip_width_px: 380,
    };
    save(&plot, stem)
}
