//! The paper's Fig. 12: the planned and the drilled trajectory in a CT slice.
//!
//! [`CtSlicePlot`] draws a greyscale image (CT values through a window level and width) at
//! its size in millimetres, equal scale on both axes, and labelled lines over it in the same
//! 2-D mm coordinates. Pixel (column `c`, row `r`) is centred at
//! `origin_mm + (c, r) · pixel_mm`; the second coordinate points up, so row 0 is at the bottom.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::deviation::tick_formatter;
use crate::figure::Figure;
use crate::fonts::FONT_FAMILY;

/// The planned trajectory's colour (green) and the drilled one's (red).
pub const PLANNED_COLOUR: [u8; 3] = [0, 200, 0];
pub const DRILLED_COLOUR: [u8; 3] = [255, 40, 40];

/// A labelled line segment in the slice's 2-D coordinates, mm.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceLine {
    pub from_mm: [f64; 2],
    /// Marked with a dot (the target, or the end of the drilled channel).
    pub to_mm: [f64; 2],
    pub colour: [u8; 3],
    /// In the legend when not empty.
    pub label: String,
    /// Whether `to` is marked with a dot.
    pub end_marker: bool,
}

impl SliceLine {
    pub fn new(
        from_mm: [f64; 2],
        to_mm: [f64; 2],
        colour: [u8; 3],
        label: impl Into<String>,
    ) -> Self {
        Self {
            from_mm,
            to_mm,
            colour,
            label: label.into(),
            end_marker: true,
        }
    }

    /// The same line without the dot at its end (an outline drawn in segments).
    pub fn without_marker(mut self) -> Self {
        self.end_marker = false;
        self
    }

    /// A planned trajectory, entry to target, in [`PLANNED_COLOUR`].
    pub fn planned(entry_mm: [f64; 2], target_mm: [f64; 2], label: impl Into<String>) -> Self {
        Self::new(entry_mm, target_mm, PLANNED_COLOUR, label)
    }

    /// A drilled channel, its start to its end, in [`DRILLED_COLOUR`].
    pub fn drilled(start_mm: [f64; 2], end_mm: [f64; 2], label: impl Into<String>) -> Self {
        Self::new(start_mm, end_mm, DRILLED_COLOUR, label)
    }

    fn is_drawable(&self) -> bool {
        self.from_mm
            .iter()
            .chain(&self.to_mm)
            .all(|v| v.is_finite())
    }
}

/// A CT slice with lines over it.
#[derive(Debug, Clone, PartialEq)]
pub struct CtSlicePlot {
    pub title: String,
    /// Intensities, row 0 first; rows shorter than the first are padded with the window's
    /// bottom (black).
    pub rows: Vec<Vec<f32>>,
    pub pixel_mm: f64,
    /// 2-D coordinates (mm) of the centre of pixel (0, 0).
    pub origin_mm: [f64; 2],
    /// Window centre and width: `level - width / 2` is black, `level + width / 2` white.
    pub window_level: f32,
    pub window_width: f32,
    pub lines: Vec<SliceLine>,
    /// Colours drawn over the image where given (a label map's structures), row 0 first.
    pub overlay: Vec<Vec<Option<[u8; 3]>>>,
    /// Legend entries for the overlay's colours.
    pub swatches: Vec<(String, [u8; 3])>,
    pub x_label: String,
    pub y_label: String,
    /// The figure's width; its height follows from the image's aspect ratio.
    pub width_px: u32,
}

const MARGIN_PX: u32 = 12;
const X_LABEL_AREA_PX: u32 = 45;
const Y_LABEL_AREA_PX: u32 = 60;
const CAPTION_PX: u32 = 22;
/// What the chart builder takes above the plot for the caption (text plus padding).
const CAPTION_BAND_PX: u32 = CAPTION_PX + 14;

impl CtSlicePlot {
    /// An 800 px wide figure of `rows` (pixels of `pixel_mm`, pixel (0, 0) at the origin),
    /// window level 0 and width 2000, axis labels "u (mm)" and "v (mm)".
    pub fn new(title: impl Into<String>, rows: Vec<Vec<f32>>, pixel_mm: f64) -> Self {
        Self {
            title: title.into(),
            rows,
            pixel_mm,
            origin_mm: [0.0, 0.0],
            window_level: 0.0,
            window_width: 2000.0,
            lines: Vec::new(),
            overlay: Vec::new(),
            swatches: Vec::new(),
            x_label: "u (mm)".into(),
            y_label: "v (mm)".into(),
            width_px: 800,
        }
    }

    pub fn with_origin(mut self, origin_mm: [f64; 2]) -> Self {
        self.origin_mm = origin_mm;
        self
    }

    pub fn with_window(mut self, level: f32, width: f32) -> Self {
        self.window_level = level;
        self.window_width = width;
        self
    }

    pub fn with_line(mut self, line: SliceLine) -> Self {
        self.lines.push(line);
        self
    }

    /// Colours over the image (`None`: the image shows), with a legend entry per name.
    pub fn with_overlay(
        mut self,
        overlay: Vec<Vec<Option<[u8; 3]>>>,
        swatches: Vec<(String, [u8; 3])>,
    ) -> Self {
        self.overlay = overlay;
        self.swatches = swatches;
        self
    }

    pub fn with_width(mut self, width_px: u32) -> Self {
        self.width_px = width_px;
        self
    }

    pub fn with_axis_labels(mut self, x: impl Into<String>, y: impl Into<String>) -> Self {
        self.x_label = x.into();
        self.y_label = y.into();
        self
    }

    /// Columns (the first row's length) and rows.
    fn pixels(&self) -> (usize, usize) {
        (self.rows.first().map_or(0, Vec::len), self.rows.len())
    }

    /// The pixel size drawn: `pixel_mm`, or 1 mm where that is not positive and finite.
    fn pixel_size_mm(&self) -> f64 {
        if self.pixel_mm > 0.0 && self.pixel_mm.is_finite() {
            self.pixel_mm
        } else {
            1.0
        }
    }

    /// The image's extent: edges of the outer pixels, mm, `([u0, u1], [v0, v1])` (one pixel
    /// for an empty image).
    pub fn extent_mm(&self) -> ([f64; 2], [f64; 2]) {
        let (w, h) = self.pixels();
        let p = self.pixel_size_mm();
        let edge = |o: f64, n: usize| [o - p / 2.0, o + p * (n.max(1) as f64 - 0.5)];
        (edge(self.origin_mm[0], w), edge(self.origin_mm[1], h))
    }

    /// The grey level (0 black .. 255 white) of an intensity through the window; non-finite
    /// intensities are black.
    pub fn grey(&self, value: f32) -> u8 {
        let lo = self.window_level - self.window_width / 2.0;
        let t = (value - lo) / self.window_width.max(f32::MIN_POSITIVE);
        if t.is_finite() {
            (t.clamp(0.0, 1.0) * 255.0).round() as u8
        } else {
            0
        }
    }

    /// Runs of equal colour in row `r`: (first column, last column, colour): the overlay's
    /// where it has one, else the grey of the intensity.
    fn runs(&self, r: usize) -> Vec<(usize, usize, [u8; 3])> {
        let (w, _) = self.pixels();
        let row = &self.rows[r];
        let over = self.overlay.get(r);
        let mut runs: Vec<(usize, usize, [u8; 3])> = Vec::new();
        for c in 0..w {
            let colour = over
                .and_then(|o| o.get(c).copied().flatten())
                .unwrap_or_else(|| {
                    let g = row.get(c).map_or(0, |&v| self.grey(v));
                    [g, g, g]
                });
            match runs.last_mut() {
                Some(run) if run.2 == colour => run.1 = c,
                _ => runs.push((c, c, colour)),
            }
        }
        runs
    }

    /// The image as rectangles, one per run of equal grey in a row.
    fn image_rects(&self) -> Vec<Rectangle<(f64, f64)>> {
        let ([u0, _], [v0, _]) = self.extent_mm();
        let p = self.pixel_size_mm();
        (0..self.pixels().1)
            .flat_map(|r| {
                self.runs(r).into_iter().map(move |(a, b, [cr, cg, cb])| {
                    let (x0, x1) = (u0 + p * a as f64, u0 + p * (b + 1) as f64);
                    let (y0, y1) = (v0 + p * r as f64, v0 + p * (r + 1) as f64);
                    Rectangle::new([(x0, y0), (x1, y1)], RGBColor(cr, cg, cb).filled())
                })
            })
            .collect()
    }
}

impl Figure for CtSlicePlot {
    /// `width_px` wide, and as high as the image at the same scale needs.
    fn size(&self) -> (u32, u32) {
        let ([u0, u1], [v0, v1]) = self.extent_mm();
        let plot_w = self
            .width_px
            .saturating_sub(2 * MARGIN_PX + Y_LABEL_AREA_PX);
        let plot_h = (f64::from(plot_w) * (v1 - v0) / (u1 - u0)).round() as u32;
        let h = plot_h + 2 * MARGIN_PX + X_LABEL_AREA_PX + CAPTION_BAND_PX;
        (self.width_px, h)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let ([u0, u1], [v0, v1]) = self.extent_mm();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FONT_FAMILY, CAPTION_PX))
            .margin(MARGIN_PX)
            .x_label_area_size(X_LABEL_AREA_PX)
            .y_label_area_size(Y_LABEL_AREA_PX)
            .build_cartesian_2d(u0..u1, v0..v1)?;
        let (x_fmt, y_fmt) = (tick_formatter(u1 - u0), tick_formatter(v1 - v0));
        chart
            .configure_mesh()
            .disable_mesh()
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 15))
            .draw()?;
        chart.draw_series(self.image_rects())?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(u0, v0), (u1, v1)],
            BLACK.stroke_width(1),
        )))?;
        for line in self.lines.iter().filter(|l| l.is_drawable()) {
            let [r, g, b] = line.colour;
            let colour = RGBColor(r, g, b);
            let (from, to) = (
                (line.from_mm[0], line.from_mm[1]),
                (line.to_mm[0], line.to_mm[1]),
            );
            let series = chart.draw_series(LineSeries::new([from, to], colour.stroke_width(2)))?;
            if !line.label.is_empty() {
                series.label(line.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
            if line.end_marker {
                chart.draw_series(std::iter::once(Circle::new(to, 4, colour.filled())))?;
            }
        }
        for (name, [r, g, b]) in &self.swatches {
            let colour = RGBColor(*r, *g, *b);
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], colour.filled())
                });
        }
        if self.lines.iter().all(|l| l.label.is_empty()) && self.swatches.is_empty() {
            return Ok(());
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
}

/// Slices side by side, each `width_px` wide, as one figure (as high as the highest).
#[derive(Debug, Clone, PartialEq)]
pub struct SliceRow {
    pub panels: Vec<CtSlicePlot>,
}

impl Figure for SliceRow {
    fn size(&self) -> (u32, u32) {
        let w = self.panels.iter().map(|p| p.size().0).sum();
        let h = self.panels.iter().map(|p| p.size().1).max().unwrap_or(0);
        (w, h)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let mut rest = root.clone();
        for p in &self.panels {
            let (w, h) = p.size();
            let (left, right) = rest.split_horizontally(w);
            p.draw(&left.shrink((0, 0), (w, h)))?;
            rest = right;
        }
        Ok(())
    }
}
