//! Fig. 7 on both simulated systems: the paper's Kalman filter removes the tracker's lag, the
//! 3 Hz low-pass adds to it, and the improved filter is quieter than the raw optical data.
//!
//! `cargo test -p otodrill-experiments --test fusion_figure -- --nocapture` prints the scores.

use otodrill_experiments::fusion_figure::{
    CSV_HEADER, FusionFigure, SIGNALS, SignalKind, run_fusion_figure, to_csv,
};
use otodrill_formats::system::SystemConfig;

fn run(system: &str) -> FusionFigure {
    let cfg = SystemConfig::load(system).unwrap();
    run_fusion_figure(&cfg, 2010).unwrap()
}

fn print(f: &FusionFigure) {
    println!(
        "\n{} (seed {}), scored {:?} s",
        f.system, f.seed, f.scored_s
    );
    for s in &f.signals {
        let c = s.score;
        println!(
            "{:36} lag {:6.1} ms  noise {:.4} mm  offset {:+.4} mm  error {:.4} mm",
            s.kind.label(),
            c.lag_ms,
            c.noise_rms_mm,
            c.offset_mm,
            c.error_rms_mm
        );
    }
}

#[test]
fn the_kalman_filters_remove_the_optical_lag_and_the_low_pass_adds_to_it() {
    for system in ["hannover", "vanderbilt"] {
        let f = run(system);
        print(&f);
        let score = |k| f.signal(k).score;
        let (raw, lp) = (score(SignalKind::Raw), score(SignalKind::LowPass));
        let (paper, improved) = (
            score(SignalKind::KalmanPaper),
            score(SignalKind::KalmanImproved),
        );
        // The tracker is ~40 ms late and its frames are held between arrivals.
        assert!(raw.lag_ms > 30.0, "{system}: raw lag {}", raw.lag_ms);
        assert!(
            paper.lag_ms < raw.lag_ms,
            "{system}: paper {} vs raw {}",
            paper.lag_ms,
            raw.lag_ms
        );
        assert!(
            lp.lag_ms > raw.lag_ms,
            "{system}: low-pass {} vs raw {}",
            lp.lag_ms,
            raw.lag_ms
        );
        assert!(
            improved.noise_rms_mm < raw.noise_rms_mm,
            "{system}: improved noise {} vs raw {}",
            improved.noise_rms_mm,
            raw.noise_rms_mm
        );
        assert!(f.reversals_s.len() >= 4, "{system}: {:?}", f.reversals_s);
    }
}

#[test]
fn the_csv_has_the_promised_header_and_one_full_row_per_filter_step() {
    let f = run("hannover");
    let csv = to_csv(&f);
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), f.t_s.len());
    assert!(rows.iter().all(|r| r.len() == 2 + SIGNALS.len()));
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    // 20 ms apart (sec. 5.3: T = 0.02 s) over the whole motion.
    assert!(
        rows.windows(2)
            .all(|w| (w[1][0] - w[0][0] - 0.02).abs() < 1e-6)
    );
    assert!(rows.last().unwrap()[0] - rows[0][0] > 9.0);
}
