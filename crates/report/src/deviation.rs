//! The deviation figure of the paper's Fig. 9 and 10: drilled-hole deviations x, y (mm) as
//! dots, their mean as a red cross, and confidence ellipses, with the histogram of each axis
//! and its fitted Gaussian below and beside the scatter. The caller computes the mean and the
//! ellipses (e.g. the paper's 3.29-sigma convention beside the 2-D chi-squared 99.9 % one);
//! the histograms and fits ([`Histogram`], [`GaussianFit`]) come from the deviations.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::figure::Figure;
use crate::fonts::FONT_FAMILY;

/// An ellipse in the plot plane, in millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct Ellipse {
    /// Centre `[x, y]`.
    pub centre_mm: [f64; 2],
    /// Semi-axes `[a, b]`: `a` along the direction `angle_rad`, `b` perpendicular to it.
    pub semi_axes_mm: [f64; 2],
    /// Angle from the +x axis to the `a` semi-axis, counter-clockwise, radians.
    pub angle_rad: f64,
    /// Legend text, e.g. "99.9 % (2-D, 3.717 sigma)".
    pub label: String,
}

impl Ellipse {
    pub fn new(
        centre_mm: [f64; 2],
        semi_axes_mm: [f64; 2],
        angle_rad: f64,
        label: impl Into<String>,
    ) -> Self {
        Self {
            centre_mm,
            semi_axes_mm,
            angle_rad,
            label: label.into(),
        }
    }

    /// Whether all numbers are finite and both semi-axes non-negative; other ellipses are not
    /// drawn.
    pub fn is_drawable(&self) -> bool {
        self.centre_mm.iter().all(|v| v.is_finite())
            && self.semi_axes_mm.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.angle_rad.is_finite()
    }

    /// `n + 1` points on the outline (the first repeated at the end, so the path closes).
    pub fn outline(&self, n: usize) -> Vec<(f64, f64)> {
        let n = n.max(3);
        let [a, b] = self.semi_axes_mm;
        let (s, c) = self.angle_rad.sin_cos();
        (0..=n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let (u, v) = (a * t.cos(), b * t.sin());
                (
                    self.centre_mm[0] + c * u - s * v,
                    self.centre_mm[1] + s * u + c * v,
                )
            })
            .collect()
    }

    /// Half-width and half-height of the axis-aligned bounding box.
    pub fn half_extent(&self) -> [f64; 2] {
        let [a, b] = self.semi_axes_mm;
        let (s, c) = self.angle_rad.sin_cos();
        [
            ((a * c).powi(2) + (b * s).powi(2)).sqrt(),
            ((a * s).powi(2) + (b * c).powi(2)).sqrt(),
        ]
    }
}

/// Equal-width bins over the finite values of a sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Lower edge of the first bin.
    pub lo: f64,
    pub bin_width: f64,
    pub counts: Vec<usize>,
}

impl Histogram {
    /// `bins` bins (at least 1) spanning the smallest to the largest finite value, the largest
    /// counted in the last bin. All values equal: one bin 0.1 wide centred on them. No finite
    /// value: `None`.
    pub fn with_bins(values: &[f64], bins: usize) -> Option<Self> {
        let finite = || values.iter().copied().filter(|v| v.is_finite());
        let lo = finite().fold(f64::INFINITY, f64::min);
        let hi = finite().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return None;
        }
        let (lo, bins, bin_width) = if hi > lo {
            let bins = bins.max(1);
            (lo, bins, (hi - lo) / bins as f64)
        } else {
            (lo - 0.05, 1, 0.1)
        };
        let mut counts = vec![0; bins];
        for v in finite() {
            let i = (((v - lo) / bin_width) as usize).min(bins - 1);
            counts[i] += 1;
        }
        Some(Self {
            lo,
            bin_width,
            counts,
        })
    }

    /// [`Self::with_bins`] with Sturges' number of bins, `ceil(log2 n) + 1` for `n` finite
    /// values.
    pub fn sturges(values: &[f64]) -> Option<Self> {
        let n = values.iter().filter(|v| v.is_finite()).count().max(1);
        Self::with_bins(values, n.next_power_of_two().trailing_zeros() as usize + 1)
    }

    /// The number of values counted.
    pub fn total(&self) -> usize {
        self.counts.iter().sum()
    }

    /// Lower and upper edge of bin `i`.
    pub fn edges(&self, i: usize) -> (f64, f64) {
        let a = self.lo + self.bin_width * i as f64;
        (a, a + self.bin_width)
    }

    /// The largest count (0 when empty).
    pub fn max_count(&self) -> usize {
        self.counts.iter().copied().max().unwrap_or(0)
    }
}

/// A normal distribution fitted to a sample: its mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianFit {
    pub mean: f64,
    /// Sample standard deviation (n - 1).
    pub sd: f64,
}

impl GaussianFit {
    /// The fit to the finite values; `None` for fewer than two of them or a zero spread.
    pub fn of(values: &[f64]) -> Option<Self> {
        let v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        if v.len() < 2 {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        (sd > 0.0).then_some(Self { mean, sd })
    }

    /// The probability density at `x`.
    pub fn density(&self, x: f64) -> f64 {
        let z = (x - self.mean) / self.sd;
        (-0.5 * z * z).exp() / (self.sd * std::f64::consts::TAU.sqrt())
    }

    /// The density scaled to a histogram's counts: `total * bin_width * density(x)`, the
    /// expected count of a bin of that width centred on `x`.
    pub fn expected_count(&self, x: f64, histogram: &Histogram) -> f64 {
        histogram.total() as f64 * histogram.bin_width * self.density(x)
    }
}

/// Fig. 9/10 of the paper: deviations of drilled holes in the plane, in millimetres.
///
/// The scatter has approximately the same scale in x and y, so ellipses keep their shape.
/// With `histograms` (the default), the histogram of the x deviations lies below it and that
/// of the y deviations beside it (bars along the scatter's own axes), each with the fitted
/// normal density scaled to the counts ([`GaussianFit::expected_count`]); the corner between
/// them gives the fits' means and SDs. Non-finite deviations are left out of everything.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviationPlot {
    pub title: String,
    pub deviations_mm: Vec<[f64; 2]>,
    /// Drawn as a red cross when given.
    pub mean_mm: Option<[f64; 2]>,
    pub ellipses: Vec<Ellipse>,
    /// Whether the per-axis histograms are drawn (`true` from [`DeviationPlot::new`]).
    pub histograms: bool,
    pub x_label: String,
    pub y_label: String,
    pub width_px: u32,
    pub height_px: u32,
}

/// Colours of successive ellipses (red and blue are taken by the mean and the dots).
const ELLIPSE_COLOURS: [RGBColor; 4] = [
    RGBColor(0, 128, 0),
    RGBColor(200, 0, 200),
    RGBColor(0, 0, 0),
    RGBColor(230, 140, 0),
];

/// Histogram bars, and the fitted density over them.
pub const BAR_COLOUR: RGBColor = RGBColor(150, 180, 225);
const FIT_COLOUR: RGBColor = RGBColor(190, 20, 20);

const MARGIN_PX: u32 = 12;
const X_LABEL_AREA_PX: u32 = 45;
const Y_LABEL_AREA_PX: u32 = 60;
const CAPTION_PX: u32 = 22;
/// The band at the top that holds the title.
const TITLE_BAND_PX: u32 = 2 * CAPTION_PX;
/// The histograms' depth as a fraction of the smaller side below the title.
const HISTOGRAM_FRACTION: f64 = 0.26;
/// The y histogram's own (unlabelled) mm axis beside the scatter.
const Y_HIST_AXIS_PX: u32 = 8;

/// Where the parts of the figure go, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layout {
    /// The scatter's area (below the title, at the left).
    scatter: (u32, u32),
    /// Depth of the x histogram below the scatter and width of the y histogram beside it;
    /// 0 without histograms.
    histogram: u32,
}

impl DeviationPlot {
    /// An 800 x 800 px plot of `deviations_mm` with histograms and axis labels
    /// "x deviation (mm)" and "y deviation (mm)".
    pub fn new(title: impl Into<String>, deviations_mm: Vec<[f64; 2]>) -> Self {
        Self {
            title: title.into(),
            deviations_mm,
            mean_mm: None,
            ellipses: Vec::new(),
            histograms: true,
            x_label: "x deviation (mm)".into(),
            y_label: "y deviation (mm)".into(),
            width_px: 800,
            height_px: 800,
        }
    }

    pub fn with_mean(mut self, mean_mm: [f64; 2]) -> Self {
        self.mean_mm = Some(mean_mm);
        self
    }

    pub fn with_ellipse(mut self, ellipse: Ellipse) -> Self {
        self.ellipses.push(ellipse);
        self
    }

    pub fn with_size(mut self, width_px: u32, height_px: u32) -> Self {
        self.width_px = width_px;
        self.height_px = height_px;
        self
    }

    pub fn with_axis_labels(mut self, x: impl Into<String>, y: impl Into<String>) -> Self {
        self.x_label = x.into();
        self.y_label = y.into();
        self
    }

    /// Whether to draw the histograms (default `true`).
    pub fn with_histograms(mut self, on: bool) -> Self {
        self.histograms = on;
        self
    }

    fn finite_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.deviations_mm
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .map(|p| (p[0], p[1]))
    }

    /// The finite deviations along axis `axis` (0: x, 1: y).
    fn component(&self, axis: usize) -> Vec<f64> {
        self.finite_points()
            .map(|(x, y)| if axis == 0 { x } else { y })
            .collect()
    }

    fn finite_mean(&self) -> Option<(f64, f64)> {
        self.mean_mm
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .map(|m| (m[0], m[1]))
    }

    fn layout(&self) -> Layout {
        let body_h = self.height_px.saturating_sub(TITLE_BAND_PX);
        let histogram = if self.histograms {
            (f64::from(self.width_px.min(body_h)) * HISTOGRAM_FRACTION) as u32
        } else {
            0
        };
        Layout {
            scatter: (
                self.width_px.saturating_sub(histogram),
                body_h.saturating_sub(histogram),
            ),
            histogram,
        }
    }

    /// The scatter's plot area (inside its axes), pixels, as the chart builder lays it out.
    pub fn scatter_plot_area_px(&self) -> (u32, u32) {
        let (w, h) = self.layout().scatter;
        (
            w.saturating_sub(2 * MARGIN_PX + Y_LABEL_AREA_PX).max(1),
            h.saturating_sub(2 * MARGIN_PX + X_LABEL_AREA_PX).max(1),
        )
    }

    /// The x and y ranges drawn: everything visible plus 10 %, stretched so that one mm has
    /// about the same length in pixels on both axes of the scatter. The histograms share them.
    pub fn ranges_mm(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        let mut include = |x: f64, y: f64, hx: f64, hy: f64| {
            lo = [lo[0].min(x - hx), lo[1].min(y - hy)];
            hi = [hi[0].max(x + hx), hi[1].max(y + hy)];
        };
        for (x, y) in self.finite_points() {
            include(x, y, 0.0, 0.0);
        }
        if let Some((x, y)) = self.finite_mean() {
            include(x, y, 0.0, 0.0);
        }
        for e in self.ellipses.iter().filter(|e| e.is_drawable()) {
            let [hx, hy] = e.half_extent();
            include(e.centre_mm[0], e.centre_mm[1], hx, hy);
        }
        if !(lo[0].is_finite() && hi[0].is_finite()) {
            lo = [-1.0, -1.0];
            hi = [1.0, 1.0];
        }
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let span = [
            (hi[0] - lo[0]).max(0.1) * 1.1,
            (hi[1] - lo[1]).max(0.1) * 1.1,
        ];
        let (area_w, area_h) = self.scatter_plot_area_px();
        let (area_w, area_h) = (f64::from(area_w), f64::from(area_h));
        let mm_per_px = (span[0] / area_w).max(span[1] / area_h);
        let half = [mm_per_px * area_w / 2.0, mm_per_px * area_h / 2.0];
        (
            [centre[0] - half[0], centre[0] + half[0]],
            [centre[1] - half[1], centre[1] + half[1]],
        )
    }
}

/// Tick labels with as many decimals as a tenth of `span` needs, and no "-0.0".
pub(crate) fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
    let decimals = (-(span / 10.0).log10().floor()).clamp(0.0, 6.0) as usize;
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        match s.strip_prefix('-') {
            Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
            _ => s,
        }
    }
}

/// Whole-number tick labels for a count axis (no "2.5 holes").
fn count_formatter(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round())
    } else {
        String::new()
    }
}

/// The count axis' upper end: the largest bar or fitted peak plus 15 %.
fn count_range(h: &Histogram, fit: Option<&GaussianFit>) -> f64 {
    let peak = fit.map_or(0.0, |f| f.expected_count(f.mean, h));
    (h.max_count() as f64).max(peak).max(1.0) * 1.15
}

/// `n` points `(mm, expected count)` of the fitted density across `range`.
fn fit_curve(fit: &GaussianFit, h: &Histogram, range: [f64; 2], n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|i| {
            let x = range[0] + (range[1] - range[0]) * i as f64 / n as f64;
            (x, fit.expected_count(x, h))
        })
        .collect()
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

impl DeviationPlot {
    fn draw_title<DB: DrawingBackend>(&self, band: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let (w, h) = band.dim_in_pixel();
        let style = TextStyle::from((FONT_FAMILY, CAPTION_PX).into_font())
            .pos(Pos::new(HPos::Center, VPos::Center));
        band.draw_text(&self.title, &style, (w as i32 / 2, h as i32 / 2))
    }

    fn draw_scatter<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let ([x0, x1], [y0, y1]) = self.ranges_mm();
        let mut chart = ChartBuilder::on(area)
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let x_fmt = tick_formatter(x1 - x0);
        let y_fmt = tick_formatter(y1 - y0);
        chart
            .configure_mesh()
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;

        let n = self.finite_points().count();
        chart
            .draw_series(
                self.finite_points()
                    .map(|p| Circle::new(p, 3, BLUE.filled())),
            )?
            .label(format!("deviations (n = {n})"))
            .legend(|p| Circle::new(p, 3, BLUE.filled()));

        if let Some((mx, my)) = self.finite_mean() {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (mx, my),
                    7,
                    RED.stroke_width(2),
                )))?
                .label(format!("mean ({mx:.2}, {my:.2}) mm"))
                .legend(|p| Cross::new(p, 5, RED.stroke_width(2)));
        }

        for (i, e) in self.ellipses.iter().filter(|e| e.is_drawable()).enumerate() {
            let colour = ELLIPSE_COLOURS[i % ELLIPSE_COLOURS.len()];
            chart
                .draw_series(LineSeries::new(e.outline(180), colour.stroke_width(2)))?
                .label(e.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }

        chart
            .configure_series_labels()
            .label_font((FONT_FAMILY, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        Ok(())
    }

    /// The x histogram below the scatter: mm along x (aligned with the scatter), counts up.
    fn draw_x_histogram<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> DrawResult<DB> {
        let values = self.component(0);
        let Some(h) = Histogram::sturges(&values) else {
            return Ok(());
        };
        let fit = GaussianFit::of(&values);
        let ([x0, x1], _) = self.ranges_mm();
        let top = count_range(&h, fit.as_ref());
        let mut chart = ChartBuilder::on(area)
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(x0..x1, 0.0..top)?;
        let x_fmt = tick_formatter(x1 - x0);
        chart
            .configure_mesh()
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&count_formatter)
            .y_labels(5)
            .x_desc(self.x_label.as_str())
            .y_desc("count")
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series((0..h.counts.len()).map(|i| {
            let (a, b) = h.edges(i);
            Rectangle::new([(a, 0.0), (b, h.counts[i] as f64)], BAR_COLOUR.filled())
        }))?;
        chart.draw_series((0..h.counts.len()).map(|i| {
            let (a, b) = h.edges(i);
            Rectangle::new([(a, 0.0), (b, h.counts[i] as f64)], BLACK.stroke_width(1))
        }))?;
        if let Some(f) = fit {
            chart.draw_series(LineSeries::new(
                fit_curve(&f, &h, [x0, x1], 200),
                FIT_COLOUR.stroke_width(2),
            ))?;
        }
        Ok(())
    }

    /// The y histogram beside the scatter: mm along y (aligned with the scatter), counts to
    /// the right.
    fn draw_y_histogram<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> DrawResult<DB> {
        let values = self.component(1);
        let Some(h) = Histogram::sturges(&values) else {
            return Ok(());
        };
        let fit = GaussianFit::of(&values);
        let (_, [y0, y1]) = self.ranges_mm();
        let right = count_range(&h, fit.as_ref());
        let mut chart = ChartBuilder::on(area)
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_HIST_AXIS_PX)
            .build_cartesian_2d(0.0..right, y0..y1)?;
        chart
            .configure_mesh()
            .x_label_formatter(&count_formatter)
            .x_labels(4)
            .y_label_formatter(&|_| String::new())
            .x_desc("count")
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series((0..h.counts.len()).map(|i| {
            let (a, b) = h.edges(i);
            Rectangle::new([(0.0, a), (h.counts[i] as f64, b)], BAR_COLOUR.filled())
        }))?;
        chart.draw_series((0..h.counts.len()).map(|i| {
            let (a, b) = h.edges(i);
            Rectangle::new([(0.0, a), (h.counts[i] as f64, b)], BLACK.stroke_width(1))
        }))?;
        if let Some(f) = fit {
            let curve = fit_curve(&f, &h, [y0, y1], 200);
            chart.draw_series(LineSeries::new(
                curve.into_iter().map(|(y, c)| (c, y)),
                FIT_COLOUR.stroke_width(2),
            ))?;
        }
        Ok(())
    }

    /// The fits' parameters, in the corner between the histograms (short lines: the corner
    /// is a quarter of the figure's smaller side).
    fn draw_fit_text<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let style = TextStyle::from((FONT_FAMILY, 13).into_font());
        let mut lines = vec![
            ("Gaussian fits".to_string(), BLACK),
            ("(mean ± SD, mm)".to_string(), BLACK),
        ];
        for (axis, name) in [(0, "x"), (1, "y")] {
            if let Some(f) = GaussianFit::of(&self.component(axis)) {
                lines.push((format!("{name}: {:.2} ± {:.2}", f.mean, f.sd), FIT_COLOUR));
            }
        }
        let x = (MARGIN_PX + Y_HIST_AXIS_PX) as i32;
        for (i, (line, colour)) in lines.iter().enumerate() {
            let y = MARGIN_PX as i32 + 18 * i as i32;
            area.draw_text(line, &style.color(colour), (x, y))?;
        }
        Ok(())
    }
}

impl Figure for DeviationPlot {
    fn size(&self) -> (u32, u32) {
        (self.width_px, self.height_px)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let (band, body) = root.split_vertically(TITLE_BAND_PX);
        self.draw_title(&band)?;
        let layout = self.layout();
        if layout.histogram == 0 {
            return self.draw_scatter(&body);
        }
        let (w, h) = layout.scatter;
        let parts = body.split_by_breakpoints([w], [h]);
        self.draw_scatter(&parts[0])?;
        self.draw_y_histogram(&parts[1])?;
        self.draw_x_histogram(&parts[2])?;
        self.draw_fit_text(&parts[3])
    }
}

#[cfg(test)]
mod tests {
    use super::tick_formatter;

    #[test]
    fn tick_labels_have_enough_decimals_and_no_negative_zero() {
        let f = tick_formatter(1.2);
        assert_eq!(f(&-0.0000001), "0.0");
        assert_eq!(f(&-0.2), "-0.2");
        assert_eq!(tick_formatter(0.05)(&0.0125), "0.013");
        assert_eq!(tick_formatter(40.0)(&12.4), "12");
    }
}
