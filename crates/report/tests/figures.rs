//! Rendering tests: real files, real pixels, and proof that text comes from the embedded font.

use std::path::PathBuf;

use otodrill_report::ct_slice::{DRILLED_COLOUR, PLANNED_COLOUR};
use otodrill_report::deviation::BAR_COLOUR;
use otodrill_report::{
    CtSlicePlot, DeviationPlot, Ellipse, FONT_FAMILY, Figure, GaussianFit, Histogram, PlotError,
    SliceLine, render_rgb, render_svg, save,
};
use plotters::coord::Shift;
use plotters::prelude::*;

fn out_dir(test: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("otodrill-report")
        .join(test)
}

fn sample_plot(title: &str) -> DeviationPlot {
    let dev = vec![
        [0.10, 0.05],
        [0.32, -0.12],
        [-0.05, 0.21],
        [0.25, 0.30],
        [0.18, -0.02],
        [f64::NAN, 0.0], // left out, must not break the ranges
    ];
    DeviationPlot::new(title, dev)
        .with_mean([0.16, 0.084])
        .with_ellipse(Ellipse::new(
            [0.16, 0.084],
            [0.5, 0.3],
            0.4,
            "99.9 % (paper, 3.29 sigma)",
        ))
        .with_ellipse(Ellipse::new(
            [0.16, 0.084],
            [0.57, 0.34],
            0.4,
            "99.9 % (2-D, 3.717 sigma)",
        ))
}

fn be_u32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

#[test]
fn save_writes_a_png_of_the_requested_size_and_an_svg_with_the_title() {
    let title = "Lateral accuracy Hannover top";
    let fig = sample_plot(title).with_size(720, 540);
    let [png, svg] = save(&fig, &out_dir("save").join("fig9.top")).unwrap();
    assert!(png.ends_with("fig9.top.png"), "{}", png.display());
    assert!(svg.ends_with("fig9.top.svg"), "{}", svg.display());

    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // The first chunk is IHDR: length 13, type, then width and height big-endian.
    assert_eq!(be_u32(&bytes[8..12]), 13);
    assert_eq!(&bytes[12..16], b"IHDR");
    assert_eq!((be_u32(&bytes[16..20]), be_u32(&bytes[20..24])), (720, 540));

    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(80)]);
    assert!(text.contains(r#"width="720""#) && text.contains(r#"height="540""#));
    assert!(text.contains(title));
    assert!(text.contains(&format!(r#"font-family="{FONT_FAMILY}""#)));
    assert!(text.contains("99.9 % (2-D, 3.717 sigma)"));
    assert!(text.contains("mean (0.16, 0.08) mm"));
}

/// A figure that writes one caption in a font family of the caller's choice.
struct Caption(&'static str);

impl Figure for Caption {
    fn size(&self) -> (u32, u32) {
        (200, 100)
    }
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        ChartBuilder::on(root)
            .caption("caption", (self.0, 20))
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        Ok(())
    }
}

#[test]
fn text_needs_the_embedded_font_and_no_system_font() {
    // Plotters' ab_glyph backend only knows registered fonts: a family we did not register
    // fails, so nothing falls back to fontconfig or the system's font folders ...
    let err = render_svg(&Caption("No Such Family For Otodrill")).unwrap_err();
    assert!(matches!(err, PlotError::Draw { .. }), "{err}");
    // ... while the embedded one, under its own name and as "sans-serif", lays text out.
    assert!(
        render_svg(&Caption(FONT_FAMILY))
            .unwrap()
            .contains("caption")
    );
    assert!(render_svg(&Caption("sans-serif")).is_ok());
}

fn dark_pixels(rgb: &[u8], width: usize, rows: std::ops::Range<usize>) -> usize {
    rgb.chunks_exact(3)
        .enumerate()
        .filter(|(i, _)| rows.contains(&(i / width)))
        .filter(|(_, p)| p.iter().all(|&c| c < 100))
        .count()
}

#[test]
fn the_title_is_rasterised_into_the_png_pixels() {
    let with = render_rgb(&sample_plot("Vanderbilt bottom side")).unwrap();
    let without = render_rgb(&sample_plot("")).unwrap();
    assert_eq!(with.len(), 800 * 800 * 3);
    // The caption sits in the top band above the plot area (22 px text centred in 44 px).
    let band = 0..32;
    let (with, without) = (
        dark_pixels(&with, 800, band.clone()),
        dark_pixels(&without, 800, band),
    );
    assert!(with > without + 100, "{with} vs {without}");
}

#[test]
fn the_mean_is_a_red_cross_and_only_then_is_there_pure_red() {
    let red = |rgb: &[u8]| rgb.chunks_exact(3).filter(|p| *p == [255, 0, 0]).count();
    let with_mean = render_rgb(&sample_plot("t")).unwrap();
    let mut no_mean = sample_plot("t");
    no_mean.mean_mm = None;
    let no_mean = render_rgb(&no_mean).unwrap();
    assert!(red(&with_mean) > 10, "{}", red(&with_mean));
    assert_eq!(red(&no_mean), 0);
}

#[test]
fn a_zero_sized_figure_is_refused() {
    let err = render_svg(&sample_plot("t").with_size(0, 100)).unwrap_err();
    assert!(matches!(
        err,
        PlotError::BadSize {
            width: 0,
            height: 100
        }
    ));
    assert!(err.to_string().contains("0x100"));
}

#[test]
fn ellipse_outline_and_extent() {
    let e = Ellipse::new([1.0, -2.0], [2.0, 1.0], std::f64::consts::FRAC_PI_2, "e");
    let pts = e.outline(360);
    assert_eq!(pts.len(), 361);
    let (first, last) = (pts[0], pts[360]);
    assert!((first.0 - last.0).abs() < 1e-12 && (first.1 - last.1).abs() < 1e-12);
    // Rotated by 90 degrees, the long axis lies along y.
    let max_y = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let max_x = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    assert!((max_y - 0.0).abs() < 1e-9, "{max_y}");
    assert!((max_x - 2.0).abs() < 1e-9, "{max_x}");
    let [hx, hy] = e.half_extent();
    assert!((hx - 1.0).abs() < 1e-12 && (hy - 2.0).abs() < 1e-12);
    assert!(!Ellipse::new([0.0, 0.0], [-1.0, 1.0], 0.0, "bad").is_drawable());
}

#[test]
fn ranges_cover_points_and_ellipses_at_equal_scale() {
    let fig = sample_plot("t").with_size(800, 500);
    let ([x0, x1], [y0, y1]) = fig.ranges_mm();
    for p in fig.deviations_mm.iter().filter(|p| p[0].is_finite()) {
        assert!(x0 < p[0] && p[0] < x1 && y0 < p[1] && p[1] < y1);
    }
    for e in &fig.ellipses {
        for (x, y) in e.outline(90) {
            assert!(x0 < x && x < x1 && y0 < y && y < y1, "({x}, {y})");
        }
    }
    // mm per pixel equal on both axes of the scatter's plot area.
    let (w, h) = fig.scatter_plot_area_px();
    let (sx, sy) = ((x1 - x0) / f64::from(w), (y1 - y0) / f64::from(h));
    assert!((sx / sy - 1.0).abs() < 1e-9, "{sx} {sy}");
    // Without histograms the scatter takes the figure: 800-24-60 by 500-24-45-44 px.
    assert_eq!(
        fig.clone().with_histograms(false).scatter_plot_area_px(),
        (716, 387)
    );
    // With them, 26 % of the smaller side (456 px below the title) goes to each histogram.
    assert_eq!((w, h), (800 - 118 - 24 - 60, 456 - 118 - 24 - 45));
    // An empty plot still has a sensible range.
    let ([a, b], _) = DeviationPlot::new("empty", vec![]).ranges_mm();
    assert!(a < -0.9 && b > 0.9);
}

/// `n` deviations from a fixed pseudo-random normal-ish sample (sum of uniforms), mm.
fn many_deviations(n: usize) -> Vec<[f64; 2]> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut normal = move || (0..12).map(|_| uniform()).sum::<f64>() - 6.0;
    (0..n)
        .map(|_| [0.2 + 0.15 * normal(), -0.05 + 0.1 * normal()])
        .collect()
}

fn rect_count(svg: &str) -> usize {
    svg.matches("<rect").count()
}

#[test]
fn histograms_add_bars_and_fitted_curves() {
    let d = many_deviations(60);
    let fig = DeviationPlot::new("Histograms", d.clone()).with_mean([0.2, -0.05]);
    let plain = fig.clone().with_histograms(false);
    let (with, without) = (render_svg(&fig).unwrap(), render_svg(&plain).unwrap());
    // Each non-empty bin is a filled bar plus its outline, in both histograms.
    let bars: usize = [0, 1]
        .map(|axis| {
            let v: Vec<f64> = d.iter().map(|p| p[axis]).collect();
            Histogram::sturges(&v)
                .unwrap()
                .counts
                .iter()
                .filter(|&&c| c > 0)
                .count()
        })
        .iter()
        .sum();
    assert!(
        rect_count(&with) >= rect_count(&without) + 2 * bars,
        "{} vs {} + 2 x {bars}",
        rect_count(&with),
        rect_count(&without)
    );
    assert!(with.contains("Gaussian fits") && !without.contains("Gaussian fit"));
    let fit = GaussianFit::of(&d.iter().map(|p| p[0]).collect::<Vec<_>>()).unwrap();
    assert!(with.contains(&format!("x: {:.2} ± {:.2}", fit.mean, fit.sd)));

    // The bars' colour is in the pixels, below and beside the scatter only.
    let bar = |rgb: &[u8], rows: std::ops::Range<usize>, cols: std::ops::Range<usize>| {
        rgb.chunks_exact(3)
            .enumerate()
            .filter(|(i, p)| {
                rows.contains(&(i / 800)) && cols.contains(&(i % 800)) && *p == BAR_COLOUR_RGB
            })
            .count()
    };
    let rgb = render_rgb(&fig).unwrap();
    let (sw, sh) = (800 - 196, 44 + 756 - 196);
    assert!(
        bar(&rgb, sh..800, 0..sw) > 500,
        "{}",
        bar(&rgb, sh..800, 0..sw)
    );
    assert!(
        bar(&rgb, 44..sh, sw..800) > 500,
        "{}",
        bar(&rgb, 44..sh, sw..800)
    );
    assert_eq!(bar(&rgb, 0..sh, 0..sw), 0);
    assert_eq!(bar(&render_rgb(&plain).unwrap(), 0..800, 0..800), 0);
    save(&fig, &out_dir("histograms").join("fig9")).unwrap();
}

const BAR_COLOUR_RGB: [u8; 3] = [BAR_COLOUR.0, BAR_COLOUR.1, BAR_COLOUR.2];

#[test]
fn histogram_bins_cover_the_sample_and_the_last_edge_counts() {
    let h = Histogram::with_bins(&[0.0, 0.5, 1.0, 1.5, 2.0, 4.0, f64::NAN], 4).unwrap();
    assert_eq!((h.lo, h.bin_width), (0.0, 1.0));
    assert_eq!(h.counts, vec![2, 2, 1, 1]);
    assert_eq!(h.total(), 6);
    assert_eq!(h.edges(3), (3.0, 4.0));
    // Sturges: 6 values, ceil(log2 6) + 1 = 4 bins; 8 values: 4; 9 values: 5.
    assert_eq!(
        Histogram::sturges(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
            .unwrap()
            .counts
            .len(),
        4
    );
    assert_eq!(
        Histogram::sturges(&[0.0; 8].map(|_| 1.0)).unwrap().counts,
        vec![8]
    );
    let nine: Vec<f64> = (0..9).map(f64::from).collect();
    assert_eq!(Histogram::sturges(&nine).unwrap().counts.len(), 5);
    assert!(Histogram::sturges(&[f64::NAN]).is_none());
}

#[test]
fn the_gaussian_fit_is_the_sample_mean_and_sd_scaled_to_the_counts() {
    // 1, 2, 3, 4, 5: mean 3, sample variance (4 + 1 + 0 + 1 + 4) / 4 = 2.5.
    let v = [1.0, 2.0, 3.0, 4.0, 5.0, f64::INFINITY];
    let f = GaussianFit::of(&v).unwrap();
    assert!((f.mean - 3.0).abs() < 1e-12);
    assert!((f.sd - 2.5f64.sqrt()).abs() < 1e-12);
    // The peak of the density is 1 / (sd sqrt(2 pi)), one SD away it is exp(-1/2) of that.
    let peak = 1.0 / (f.sd * (2.0 * std::f64::consts::PI).sqrt());
    assert!((f.density(3.0) - peak).abs() < 1e-12);
    assert!((f.density(3.0 + f.sd) - peak * (-0.5f64).exp()).abs() < 1e-12);
    // Scaled to a histogram of 5 values in bins 0.8 wide: 5 * 0.8 * density.
    let h = Histogram::with_bins(&v, 5).unwrap();
    assert!((h.bin_width - 0.8).abs() < 1e-12);
    assert!((f.expected_count(3.0, &h) - 4.0 * peak).abs() < 1e-12);
    // The scaled density's area equals the count (Riemann sum over +-8 SD).
    let dx = 0.01;
    let area: f64 = (-800..=800)
        .map(|i| f.expected_count(3.0 + f64::from(i) * dx * f.sd / 1.0, &h) * dx * f.sd)
        .sum();
    assert!((area / h.bin_width - 5.0).abs() < 1e-6, "{area}");
    assert!(GaussianFit::of(&[1.0]).is_none());
    assert!(GaussianFit::of(&[2.0, 2.0]).is_none());
}

/// 120 x 40 pixels of 0.5 mm: three vertical bands, -1000, 0 and 1000, with a darker channel
/// along the middle of the right two thirds.
fn bands_slice() -> CtSlicePlot {
    let rows: Vec<Vec<f32>> = (0..40)
        .map(|r| {
            (0..120)
                .map(|c| match (c / 40, (18..22).contains(&r) && c >= 40) {
                    (0, _) => -1000.0,
                    (_, true) => -600.0,
                    (1, _) => 0.0,
                    _ => 1000.0,
                })
                .collect()
        })
        .collect();
    CtSlicePlot::new("Trajectory 1: planned and drilled", rows, 0.5)
        .with_origin([-10.0, -10.0])
        .with_window(0.0, 2000.0)
        .with_line(SliceLine::planned([10.0, 0.0], [49.0, 0.0], "planned"))
        .with_line(SliceLine::drilled([10.0, 0.3], [48.5, 0.8], "drilled"))
}

#[test]
fn a_ct_slice_is_drawn_through_its_window_at_equal_scale_with_its_lines() {
    let fig = bands_slice();
    assert_eq!(fig.extent_mm(), ([-10.25, 49.75], [-10.25, 9.75]));
    // Window level 0, width 2000: -1000 black, 0 mid-grey, 1000 and above white.
    assert_eq!(
        [-1000.0, -1500.0, 0.0, 1000.0, 3000.0, f32::NAN].map(|v| fig.grey(v)),
        [0, 0, 128, 255, 255, 0]
    );
    // 60 mm by 20 mm: the plot area is three times as wide as high.
    let (w, h) = fig.size();
    assert_eq!(w, 800);
    let plot_w = 800.0 - 84.0;
    let plot_h = f64::from(h) - 24.0 - 45.0 - 36.0;
    assert!((plot_w / plot_h - 3.0).abs() < 0.01, "{plot_w} x {plot_h}");

    let rgb = render_rgb(&fig).unwrap();
    let px = |x: usize, y: usize| -> [u8; 3] {
        let i = 3 * (x + 800 * y);
        [rgb[i], rgb[i + 1], rgb[i + 2]]
    };
    // A row a quarter of the plot's height from its bottom (clear of the lines and legend).
    let y = (f64::from(h) - 57.0 - plot_h / 4.0) as usize;
    let x = |f: f64| (72.0 + f * plot_w) as usize;
    assert_eq!(px(x(1.0 / 6.0), y), [0, 0, 0]);
    assert_eq!(px(x(0.5), y), [128, 128, 128]);
    assert_eq!(px(x(5.0 / 6.0), y), [255, 255, 255]);
    let count = |c: [u8; 3]| rgb.chunks_exact(3).filter(|p| *p == c).count();
    assert!(count(PLANNED_COLOUR) > 300, "{}", count(PLANNED_COLOUR));
    assert!(count(DRILLED_COLOUR) > 300, "{}", count(DRILLED_COLOUR));

    let svg = render_svg(&fig).unwrap();
    assert!(svg.contains("planned") && svg.contains("drilled"));
    // Equal greys in a row share one rectangle: at most 5 runs in each of 40 rows.
    assert!(rect_count(&svg) < 40 * 5 + 50, "{}", rect_count(&svg));
    save(&fig, &out_dir("ct_slice").join("fig12")).unwrap();
}
