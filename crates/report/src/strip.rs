//! A strip plot: for each category one row of dots, one per value, in panels side by side that
//! share the categories, each with an optional limit drawn as a red line (a fault campaign's
//! stop latencies and true excursions per fault kind), and optional reference values per
//! category drawn as red ticks (a study's distributions beside the paper's values).

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::figure::Figure;
use crate::fonts::FONT_FAMILY;

/// One panel: its values per category (in the plot's category order), its axis label and an
/// optional limit with its label.
#[derive(Debug, Clone, PartialEq)]
pub struct Strip {
    pub caption: String,
    pub y_label: String,
    pub values: Vec<Vec<f64>>,
    pub limit: Option<(f64, String)>,
    /// Per category, a reference value (empty: none).
    pub references: Vec<Option<f64>>,
}

/// Strips side by side over shared categories, one row per category.
#[derive(Debug, Clone, PartialEq)]
pub struct StripPlot {
    pub title: String,
    pub categories: Vec<String>,
    pub strips: Vec<Strip>,
    /// Each strip's width (the first also carries the category names).
    pub strip_width_px: u32,
}

const TITLE_PX: u32 = 36;
const NAMES_PX: u32 = 170;
const ROW_PX: u32 = 26;
const AXES_PX: u32 = 110;

impl StripPlot {
    /// The x range of a strip: its finite values and its limit, from 0, plus 10 %.
    fn x_max(s: &Strip) -> f64 {
        let top = s
            .values
            .iter()
            .flatten()
            .copied()
            .chain(s.limit.as_ref().map(|l| l.0))
            .chain(s.references.iter().flatten().copied())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        if top > 0.0 { top * 1.1 } else { 1.0 }
    }

    fn draw_strip<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        s: &Strip,
        first: bool,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.categories.len().max(1);
        let x1 = Self::x_max(s);
        let mut chart = ChartBuilder::on(area)
            .caption(&s.caption, (FONT_FAMILY, 14))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(if first { NAMES_PX } else { 10 })
            .build_cartesian_2d(0.0..x1, -0.5..(n as f64 - 0.5))?;
        let names = self.categories.clone();
        chart
            .configure_mesh()
            .x_desc(s.y_label.as_str())
            .y_labels(n)
            .y_label_formatter(&|y| {
                let k = y.round();
                match (k - y).abs() < 1e-6 && k >= 0.0 && first {
                    true => names.get(k as usize).cloned().unwrap_or_default(),
                    false => String::new(),
                }
            })
            .label_style((FONT_FAMILY, 12))
            .axis_desc_style((FONT_FAMILY, 13))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (k, vals) in s.values.iter().enumerate() {
            let count = vals.len().max(1) as f64;
            chart.draw_series(vals.iter().enumerate().filter(|(_, v)| v.is_finite()).map(
                |(i, v)| {
                    // Spread the dots of one row a little so that equal values stay visible.
                    let dy = (i as f64 / count - 0.5) * 0.5;
                    Circle::new((*v, k as f64 + dy), 2, RGBColor(31, 119, 180).filled())
                },
            ))?;
        }
        for (k, r) in s.references.iter().enumerate() {
            let Some(x) = r.filter(|x| x.is_finite()) else {
                continue;
            };
            let y = k as f64;
            chart.draw_series(LineSeries::new(
                [(x, y - 0.4), (x, y + 0.4)],
                RGBColor(214, 39, 40).stroke_width(3),
            ))?;
        }
        if let Some((x, label)) = &s.limit {
            chart.draw_series(LineSeries::new(
                [(*x, -0.5), (*x, n as f64 - 0.5)],
                RGBColor(214, 39, 40).stroke_width(2),
            ))?;
            chart.draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, n as f64 - 0.6),
                (FONT_FAMILY, 12).into_font().color(&RGBColor(214, 39, 40)),
            )))?;
        }
        Ok(())
    }
}

impl Figure for StripPlot {
    fn size(&self) -> (u32, u32) {
        let panels = self.strips.len().max(1) as u32;
        let rows = self.categories.len().max(1) as u32;
        (
            NAMES_PX + panels * self.strip_width_px,
            TITLE_PX + AXES_PX + rows * ROW_PX,
        )
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let (title, body) = root.split_vertically(TITLE_PX);
        title.titled(&self.title, (FONT_FAMILY, 20))?;
        let mut rest = body;
        for (i, s) in self.strips.iter().enumerate() {
            let w = self.strip_width_px + if i == 0 { NAMES_PX } else { 0 };
            let (panel, right) = rest.split_horizontally(w);
            self.draw_strip(&panel, s, i == 0)?;
            rest = right;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_strip_plot_renders_to_svg_with_its_categories_and_limit() {
        let p = StripPlot {
            title: "t".into(),
            categories: vec!["occlude-tool".into(), "robot-silent".into()],
            strips: vec![Strip {
                caption: "latency".into(),
                y_label: "cycles".into(),
                values: vec![vec![0.0, 1.0], vec![f64::NAN, 2.0]],
                limit: Some((2.0, "persistence + 1".into())),
                references: vec![None, Some(1.5)],
            }],
            strip_width_px: 300,
        };
        let svg = crate::figure::render_svg(&p).unwrap();
        assert!(svg.contains("robot-silent") && svg.contains("persistence + 1"));
    }
}
