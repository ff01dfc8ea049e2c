//! The study's figure: per system, face and pipeline one row of dots, one per seed, for
//! Table 1's mean + radius, the major axis's sd and the mean's size, with the paper's value of
//! each row as a red tick; and the absolute experiment's mean target and axis errors.

use std::path::{Path, PathBuf};

use otodrill_report::figure::{PlotError, save};
use otodrill_report::strip::{Strip, StripPlot};

use super::summary::{Distribution, StudySummary, title};

/// The lateral experiment's rows: category names, and per row the distributions of
/// `mean_plus_radius_mm`, `sd_major_mm` and |mean| with the paper's values.
type Rows = (Vec<String>, [Vec<Vec<f64>>; 3], [Vec<Option<f64>>; 3]);

fn lateral_rows(s: &StudySummary) -> Rows {
    let (mut names, mut values, mut paper) = (
        Vec::new(),
        [vec![], vec![], vec![]],
        [vec![], vec![], vec![]],
    );
    for (system, faces) in &s.systems {
        for (face, f) in faces {
            for (pipeline, cols) in &f.pipelines {
                names.push(format!("{} {face}, {pipeline}", title(system)));
                let get = |k: &str| {
                    cols.get(k)
                        .map(|d: &Distribution| d.values.clone())
                        .unwrap_or_default()
                };
                let (mx, my) = (get("mean_x_mm"), get("mean_y_mm"));
                values[0].push(get("mean_plus_radius_mm"));
                values[1].push(get("sd_major_mm"));
                values[2].push(mx.iter().zip(&my).map(|(x, y)| x.hypot(*y)).collect());
                let t = f.table_1.as_ref();
                let p = |k: &str| t.and_then(|t| t.get(k).copied());
                paper[0].push(p("mean_plus_radius_mm"));
                paper[1].push(p("sd_major_mm"));
                paper[2].push(p("mean_x_mm").zip(p("mean_y_mm")).map(|(x, y)| x.hypot(y)));
            }
        }
    }
    for (pipeline, a) in &s.absolute {
        names.push(format!("{} absolute, {pipeline}", title(&a.system)));
        values[0].push(a.target_error_mm.values.clone());
        values[1].push(a.axis_error_mm.values.clone());
        values[2].push(Vec::new());
        paper[0].push(a.paper.get("target_error_mm").map(|p| p[0]));
        paper[1].push(a.paper.get("axis_error_mm").map(|p| p[0]));
        paper[2].push(None);
    }
    (names, values, paper)
}

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn write(s: &StudySummary, stem: &Path) -> Result<[PathBuf; 2], PlotError> {
    let (categories, [m, sd, mean], [pm, psd, pmean]) = lateral_rows(s);
    let strip = |caption: &str, values, references| Strip {
        caption: caption.into(),
        y_label: "mm".into(),
        values,
        limit: None,
        references,
    };
    let plot = StripPlot {
        title: format!(
            "Seeds {} to {}: one dot per seed, the paper's value in red",
            s.seeds[0], s.seeds[1]
        ),
        categories,
        strips: vec![
            strip("Mean + 99.9% radius (absolute: mean target error)", m, pm),
            strip("Sd of the major axis (absolute: mean axis error)", sd, psd),
            strip("Size of the mean deviation", mean, pmean),
        ],
        strip_width_px: 340,
    };
    save(&plot, stem)
}
