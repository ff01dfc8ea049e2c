//! A study's report.md: Table 1's columns as distributions beside the paper's row, the paired
//! difference of the pipelines, the absolute experiment, and the prediction's coverage.

use std::fmt::Write as _;

use super::summary::{Distribution, StudySummary, TABLE_1, title};

fn cell(d: &Distribution) -> String {
    format!(
        "{:.3} [{:.3}, {:.3}]",
        d.median, d.median_ci95[0], d.median_ci95[1]
    )
}

fn header(first: &str) -> String {
    let cols: Vec<&str> = TABLE_1.iter().map(|c| c.0).collect();
    format!(
        "| {first} | {} |\n|---|{}\n",
        cols.join(" | "),
        "---|".repeat(cols.len())
    )
}

fn lateral(s: &StudySummary, md: &mut String) {
    md.push_str("## The lateral experiment (Table 1)\n\nEach cell: the median over the seeds [its bootstrap 95 % interval]; the 10th to 90th percentile in `study.json`.\n\n");
    for (system, faces) in &s.systems {
        let _ = writeln!(md, "### {}\n", title(system));
        md.push_str(&header("face, pipeline"));
        for (face, f) in faces {
            if let Some(t) = &f.table_1 {
                let vals: Vec<String> = TABLE_1.iter().map(|c| format!("{:.3}", t[c.0])).collect();
                let _ = writeln!(md, "| {face}, paper's Table 1 | {} |", vals.join(" | "));
            }
            for (p, cols) in &f.pipelines {
                let vals: Vec<String> = TABLE_1.iter().map(|c| cell(&cols[c.0])).collect();
                let _ = writeln!(md, "| {face}, {p} | {} |", vals.join(" | "));
            }
        }
        md.push('\n');
    }
    if s.paired.is_empty() {
        return;
    }
    md.push_str("### Improved minus paper, seed by seed\n\n");
    md.push_str(&header("system, face"));
    for (system, faces) in &s.paired {
        for (face, cols) in faces {
            let vals: Vec<String> = TABLE_1.iter().map(|c| cell(&cols[c.0])).collect();
            let _ = writeln!(md, "| {}, {face} | {} |", title(system), vals.join(" | "));
        }
    }
    md.push('\n');
}

fn absolute(s: &StudySummary, md: &mut String) {
    if s.absolute.is_empty() {
        return;
    }
    md.push_str("## The absolute experiment (sec. 6.4)\n\nPer seed the mean and sd over the six trajectories, as the paper gives them; the medians over the seeds [bootstrap 95 %], and the 10th to 90th percentile.\n\n| system, pipeline | target error, mean | target error, sd | axis error, mean | axis error, sd |\n|---|---|---|---|---|\n");
    for (p, a) in &s.absolute {
        let [t, ts] = a.paper["target_error_mm"];
        let [x, xs] = a.paper["axis_error_mm"];
        let _ = writeln!(
            md,
            "| {}, paper's sec. 6.4 | {t:.2} | {ts:.2} | {x:.2} | {xs:.2} |",
            title(&a.system)
        );
        let c = |d: &Distribution| format!("{} ({:.2} to {:.2})", cell(d), d.p10, d.p90);
        let _ = writeln!(
            md,
            "| {}, {p} | {} | {} | {} | {} |",
            title(&a.system),
            c(&a.target_error_mm),
            c(&a.target_error_sd_mm),
            c(&a.axis_error_mm),
            c(&a.axis_error_sd_mm)
        );
    }
    md.push('\n');
}

fn prediction(s: &StudySummary, md: &mut String) {
    md.push_str("## The prediction before drilling\n\nThe share of holes (2-D, both faces) and of absolute targets (3-D) inside the radius predicted for them before drilling, and the median predicted 99 % radius over the pooled measured 99th percentile (goal: at least 99 % inside, a ratio at most 1.5).\n\n| pipeline | holes inside 99 % | targets inside 99 % | holes inside 99.9 % | targets inside 99.9 % | radius ratio, holes | radius ratio, targets |\n|---|---|---|---|---|---|---|\n");
    let p = &s.prediction;
    for (name, c) in &p.coverage {
        let (c9, r) = (&p.coverage_999[name], &p.radius_ratio[name]);
        let _ = writeln!(
            md,
            "| {name} | {:.1} % of {} | {:.1} % of {} | {:.1} % | {:.1} % | {:.2} | {:.2} |",
            100.0 * c.lateral,
            c.lateral_n,
            100.0 * c.absolute,
            c.absolute_n,
            100.0 * c9.lateral,
            100.0 * c9.absolute,
            r.lateral,
            r.absolute
        );
    }
    md.push('\n');
}

/// The report's markdown; `figure` is the figure's file name beside it.
pub fn markdown(s: &StudySummary, figure: &str) -> String {
    let mut md = format!(
        "# otodrill study: seeds {} to {}\n\nThe paper's experiments (Baron et al. 2010, sec. 6) on the simulated systems for every seed, through the demo's session, pipelines {}; holes not finished, by the check that stopped them: {:?}; {:.0} s.\n\n![distributions over the seeds beside the paper's values]({figure})\n\n",
        s.seeds[0],
        s.seeds[1],
        s.pipelines.join(" and "),
        s.failed_holes,
        s.wall_s
    );
    lateral(s, &mut md);
    absolute(s, &mut md);
    prediction(s, &mut md);
    md
}
