//! A multi-series line plot over time (the paper's Fig. 7): the same lines drawn in one or more
//! stacked panels, each over its own time range (the whole record, a zoom on a detail), with
//! one legend for all panels in a strip below them, so that it never hides a line.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::Figure;
use crate::fonts::FONT_FAMILY;

/// One line: `(x, y)` points in drawing order; non-finite points are left out.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// RGB; `None` takes the next colour of the default palette.
    pub colour: Option<[u8; 3]>,
    pub width_px: u32,
}

impl Line {
    /// A 1 px line in the palette's colour for its position.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            colour: None,
            width_px: 1,
        }
    }

    pub fn with_colour(mut self, rgb: [u8; 3]) -> Self {
        self.colour = Some(rgb);
        self
    }

    pub fn with_width(mut self, width_px: u32) -> Self {
        self.width_px = width_px;
        self
    }

    fn finite_in(&self, x: [f64; 2]) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.points
            .iter()
            .copied()
            .filter(move |(px, py)| px.is_finite() && py.is_finite() && *px >= x[0] && *px <= x[1])
    }
}

/// One panel: a caption and the x range it shows (`None`: all points).
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub caption: String,
    pub x_range: Option<[f64; 2]>,
}

/// Lines over x (time) in stacked panels, with a shared legend below.
///
/// Each panel's y range covers the finite points inside its x range, plus 5 %. Without panels
/// the plot has one, over all points, without a caption.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSeriesPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<Line>,
    pub panels: Vec<Panel>,
    pub width_px: u32,
    pub height_px: u32,
}

/// Colours of lines that name none.
const PALETTE: [RGBColor; 6] = [
    RGBColor(30, 90, 220),
    RGBColor(230, 140, 0),
    RGBColor(0, 150, 60),
    RGBColor(200, 0, 200),
    RGBColor(200, 30, 30),
    RGBColor(0, 0, 0),
];

const MARGIN_PX: u32 = 10;
const CAPTION_PX: u32 = 22;
const PANEL_CAPTION_PX: u32 = 16;
const LEGEND_ROW_PX: i32 = 22;
const LEGEND_COLUMNS: usize = 2;

impl TimeSeriesPlot {
    /// A 1100 x 900 px plot without lines or panels.
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            lines: Vec::new(),
            panels: Vec::new(),
            width_px: 1100,
            height_px: 900,
        }
    }

    pub fn with_line(mut self, line: Line) -> Self {
        self.lines.push(line);
        self
    }

    /// Adds a panel below the others over `x_range` (`None`: all points).
    pub fn with_panel(mut self, caption: impl Into<String>, x_range: Option<[f64; 2]>) -> Self {
        self.panels.push(Panel {
            caption: caption.into(),
            x_range,
        });
        self
    }

    pub fn with_size(mut self, width_px: u32, height_px: u32) -> Self {
        self.width_px = width_px;
        self.height_px = height_px;
        self
    }

    /// The panels drawn: those given, or one over everything.
    fn drawn_panels(&self) -> Vec<Panel> {
        if self.panels.is_empty() {
            vec![Panel {
                caption: String::new(),
                x_range: None,
            }]
        } else {
            self.panels.clone()
        }
    }

    fn colour(&self, i: usize) -> RGBColor {
        match self.lines[i].colour {
            Some([r, g, b]) => RGBColor(r, g, b),
            None => PALETTE[i % PALETTE.len()],
        }
    }

    /// The x and y ranges a panel over `x_range` draws (`[-1, 1]` where nothing is finite).
    pub fn ranges(&self, x_range: Option<[f64; 2]>) -> ([f64; 2], [f64; 2]) {
        let all = [f64::NEG_INFINITY, f64::INFINITY];
        let x_sel = x_range.unwrap_or(all);
        let (mut x, mut y) = (
            [f64::INFINITY, f64::NEG_INFINITY],
            [f64::INFINITY, f64::NEG_INFINITY],
        );
        for (px, py) in self.lines.iter().flat_map(|l| l.finite_in(x_sel)) {
            x = [x[0].min(px), x[1].max(px)];
            y = [y[0].min(py), y[1].max(py)];
        }
        let x = x_range.unwrap_or(x);
        (padded(x, 0.0), padded(y, 0.05))
    }

    fn legend_height(&self) -> u32 {
        let rows = self.lines.len().div_ceil(LEGEND_COLUMNS) as u32;
        rows * LEGEND_ROW_PX as u32 + 2 * MARGIN_PX
    }

    fn draw_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        panel: &Panel,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let ([x0, x1], [y0, y1]) = self.ranges(panel.x_range);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.caption, (FONT_FAMILY, PANEL_CAPTION_PX))
            .margin(MARGIN_PX)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FONT_FAMILY, 13))
            .axis_desc_style((FONT_FAMILY, 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (i, line) in self.lines.iter().enumerate() {
            let style = self.colour(i).stroke_width(line.width_px);
            chart.draw_series(LineSeries::new(line.finite_in([x0, x1]), style))?;
        }
        Ok(())
    }

    fn draw_legend<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (w, _) = area.dim_in_pixel();
        let column_px = (w as i32 - 2 * MARGIN_PX as i32) / LEGEND_COLUMNS as i32;
        let font = TextStyle::from((FONT_FAMILY, 14).into_font());
        for (i, line) in self.lines.iter().enumerate() {
            let x = MARGIN_PX as i32 + (i % LEGEND_COLUMNS) as i32 * column_px + 60;
            let y = MARGIN_PX as i32 + (i / LEGEND_COLUMNS) as i32 * LEGEND_ROW_PX;
            let mid = y + LEGEND_ROW_PX / 2;
            let style = self.colour(i).stroke_width(line.width_px.max(2));
            area.draw(&PathElement::new(vec![(x, mid), (x + 30, mid)], style))?;
            area.draw(&Text::new(
                line.label.clone(),
                (x + 38, mid - 8),
                font.clone(),
            ))?;
        }
        Ok(())
    }
}

/// `r` widened by `fraction` of its span on each side (to at least 1e-3 in all), or `[-1, 1]`
/// when it is not finite.
fn padded(r: [f64; 2], fraction: f64) -> [f64; 2] {
    if !(r[0].is_finite() && r[1].is_finite()) {
        return [-1.0, 1.0];
    }
    let span = (r[1] - r[0]).max(1e-3);
    let centre = (r[0] + r[1]) / 2.0;
    let half = span * (0.5 + fraction);
    [centre - half, centre + half]
}

impl Figure for TimeSeriesPlot {
    fn size(&self) -> (u32, u32) {
        (self.width_px, self.height_px)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let body = root.titled(&self.title, (FONT_FAMILY, CAPTION_PX))?;
        let (_, h) = body.dim_in_pixel();
        let (plots, legend) = body.split_vertically(h.saturating_sub(self.legend_height()));
        let panels = self.drawn_panels();
        for (area, panel) in plots.split_evenly((panels.len(), 1)).iter().zip(&panels) {
            self.draw_panel(area, panel)?;
        }
        self.draw_legend(&legend)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_cover_the_points_inside_the_panel_and_pad_y() {
        let p = TimeSeriesPlot::new("t", "x", "y")
            .with_line(Line::new(
                "a",
                vec![(0.0, 0.0), (1.0, 10.0), (2.0, f64::NAN)],
            ))
            .with_line(Line::new("b", vec![(3.0, -10.0)]));
        let (x, y) = p.ranges(None);
        assert_eq!(x, [0.0, 3.0]);
        assert!(
            (y[0] + 11.0).abs() < 1e-9 && (y[1] - 11.0).abs() < 1e-9,
            "{y:?}"
        );
        let (x, y) = p.ranges(Some([0.5, 1.5]));
        assert_eq!(x, [0.5, 1.5]);
        assert!(y[0] < 10.0 && y[1] > 10.0, "{y:?}");
        assert_eq!(
            TimeSeriesPlot::new("t", "x", "y").ranges(None).1,
            [-1.0, 1.0]
        );
    }
}
