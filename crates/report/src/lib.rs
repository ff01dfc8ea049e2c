//! Layer 7 helpers: figures saved as PNG and SVG, with text in an embedded font.
//!
//! A [`Figure`] knows its size in pixels and how to draw itself on any plotters backend;
//! [`save`] writes it twice, `stem.png` and `stem.svg`. Text is laid out with DejaVu Sans,
//! compiled into the binary and registered with plotters' `ab_glyph` font table on first use
//! ([`fonts::ensure_registered`]), so no system font library (fontconfig, FreeType) is needed.
//!
//! Figures so far: [`DeviationPlot`], the drilled-hole deviation scatter of the paper's
//! Fig. 9/10 with per-axis histograms and fitted Gaussians, and [`CtSlicePlot`], the planned
//! and the drilled trajectory over a CT slice (Fig. 12). Figures draw what they are given; the
//! caller computes the statistics (the histograms and their fits excepted).
//!
//! Coordinates on plots are millimetres, as everywhere in otodrill.

pub mod ct_slice;
pub mod deviation;
pub mod figure;
pub mod fonts;
pub mod strip;
pub mod timeseries;

pub use ct_slice::{CtSlicePlot, SliceLine, SliceRow};
pub use deviation::{DeviationPlot, Ellipse, GaussianFit, Histogram};
pub use figure::{Figure, PlotError, render_rgb, render_svg, save};
pub use fonts::FONT_FAMILY;
pub use timeseries::{Line, Panel, TimeSeriesPlot};
