//! Figures (plotters): line charts to PNG or SVG, chosen by the file extension. A font is
//! embedded (DejaVu Sans, `assets/`), so PNGs render on machines without fonts.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One curve.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// A polyline.
    Line,
    /// Stems from the axis (spectral lines).
    Stems,
    /// A dot per point (a scatter of samples).
    Dots,
}

/// A panel of a figure.
pub struct Panel<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series<'a>>,
    /// Vertical marker lines (x, label).
    pub markers: Vec<(f64, String)>,
}

/// Errors writing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plot {path}: unknown extension (use .png or .svg)")]
    Extension { path: String },
    #[error("plot {path}: {reason}")]
    Draw { path: String, reason: String },
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Writes the panels stacked vertically into `path` (.png or .svg).
pub fn write_figure(path: &Path, panels: &[Panel]) -> Result<(), PlotError> {
    register_font();
    let name = path.display().to_string();
    let err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: name.clone(),
        reason: e.to_string(),
    };
    let size = (1000, 380 * panels.len() as u32);
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root, panels).map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))
        }
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw(&root, panels).map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))
        }
        _ => Err(PlotError::Extension { path: name }),
    }
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (if log { 1.0 } else { 0.0 }, if log { 10.0 } else { 1.0 });
    }
    if log {
        (lo / 1.2, hi * 1.2)
    } else if hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    } else {
        (lo - 1.0, hi + 1.0)
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        let xs = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1));
        let (x0, x1) = range(xs, panel.log_x);
        let (mut y0, y1) = range(ys, panel.log_y);
        if panel.series.iter().any(|s| s.style == Style::Stems) && !panel.log_y {
            y0 = y0.min(0.0);
        }
        let mut builder = ChartBuilder::on(area);
        builder
            .caption(panel.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80);
        macro_rules! finish {
            ($chart:expr) => {{
                let mut chart = $chart;
                chart
                    .configure_mesh()
                    .x_desc(panel.x_label)
                    .y_desc(panel.y_label)
                    .label_style(("sans-serif", 14))
                    .draw()?;
                for (i, s) in panel.series.iter().enumerate() {
                    let color = PALETTE[i % PALETTE.len()];
                    if s.style == Style::Dots {
                        chart
                            .draw_series(
                                s.points.iter().map(|&p| Circle::new(p, 3, color.filled())),
                            )?
                            .label(s.name)
                            .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
                    } else if s.style == Style::Stems {
                        let base = if panel.log_y { y0 } else { 0.0 };
                        chart
                            .draw_series(s.points.iter().map(|&(x, y)| {
                                PathElement::new(vec![(x, base), (x, y)], color.stroke_width(2))
                            }))?
                            .label(s.name)
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                            });
                    } else {
                        chart
                            .draw_series(LineSeries::new(
                                s.points.iter().copied(),
                                color.stroke_width(2),
                            ))?
                            .label(s.name)
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                            });
                    }
                }
                for (x, label) in &panel.markers {
                    let grey = RGBColor(120, 120, 120);
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(*x, y0), (*x, y1)],
                        grey.stroke_width(1),
                    )))?;
                    chart.draw_series(std::iter::once(Text::new(
                        label.clone(),
                        (*x, y1),
                        ("sans-serif", 13).into_font().color(&grey),
                    )))?;
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 14))
                    .draw()?;
            }};
        }
        match (panel.log_x, panel.log_y) {
            (true, true) => {
                finish!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?)
            }
            (true, false) => finish!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?),
            (false, true) => finish!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?),
            (false, false) => finish!(builder.build_cartesian_2d(x0..x1, y0..y1)?),
        }
    }
    Ok(())
}
