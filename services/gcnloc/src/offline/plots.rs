//! Plots of `gcnloc eval --plots <dir>` (plotters, PNG and SVG): grouped bar charts of
//! top-1 accuracy. Text is drawn with the bundled DejaVu Sans Mono (assets/, its licence
//! beside it), so no system font library is needed.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

use crate::BoxError;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSansMono.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // A bundled, valid font: failure here is a build defect.
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .map_err(|_| "bundled font")
            .expect("the bundled font parses");
    });
}

/// A grouped bar chart: one group per label on the x axis, one bar per series in each.
pub struct Bars {
    pub title: String,
    pub y_label: String,
    pub groups: Vec<String>,
    /// (series name, one value in [0, 1] per group).
    pub series: Vec<(String, Vec<f64>)>,
}

/// Size of every plot, pixels.
pub const SIZE: (u32, u32) = (1200, 600);

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn bar_chart(stem: &Path, bars: &Bars) -> Result<(), BoxError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(BitMapBackend::new(&png, SIZE).into_drawing_area(), bars)
        .map_err(|e| format!("{}: {e}", png.display()))?;
    draw(SVGBackend::new(&svg, SIZE).into_drawing_area(), bars)
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok(())
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, bars: &Bars) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let groups = bars.groups.len().max(1);
    // Below 0: room for the group labels, drawn inside the plot.
    let mut chart = ChartBuilder::on(&root)
        .caption(&bars.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(10)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..groups as f64, -0.12f64..1.05)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc(bars.y_label.as_str())
        .y_label_formatter(&|y| {
            if *y < -1e-9 {
                String::new()
            } else {
                format!("{y:.1}")
            }
        })
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    let n = bars.series.len().max(1) as f64;
    let width = 0.8 / n;
    for (s, (name, values)) in bars.series.iter().enumerate() {
        let color = Palette99::pick(s).to_rgba();
        chart
            .draw_series(values.iter().enumerate().map(move |(g, v)| {
                let x0 = g as f64 + 0.1 + s as f64 * width;
                Rectangle::new(
                    [(x0, 0.0), (x0 + width * 0.95, v.clamp(0.0, 1.0))],
                    color.filled(),
                )
            }))
            .map_err(e)?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], color.filled()));
    }
    let label_style = TextStyle::from(("sans-serif", 13).into_font()).pos(
        plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Center,
        ),
    );
    chart
        // At most about 30 labels, so that they do not overlap.
        .draw_series(
            bars.groups
                .iter()
                .enumerate()
                .step_by(groups.div_ceil(30))
                .map(|(g, label)| {
                    Text::new(label.clone(), (g as f64 + 0.5, -0.06), label_style.clone())
                }),
        )
        .map_err(e)?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// A line chart on [0, 1] × [0, 1]: one polyline per series (PR curves, reliability
/// diagrams), optionally with the diagonal y = x (a perfectly calibrated method).
pub struct Lines {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
    pub diagonal: bool,
}

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn line_chart(stem: &Path, lines: &Lines) -> Result<(), BoxError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let size = (800, 700);
    draw_lines(BitMapBackend::new(&png, size).into_drawing_area(), lines)
        .map_err(|e| format!("{}: {e}", png.display()))?;
    draw_lines(SVGBackend::new(&svg, size).into_drawing_area(), lines)
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, lines: &Lines) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(&lines.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..1.0, 0f64..1.02)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(lines.x_label.as_str())
        .y_desc(lines.y_label.as_str())
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    if lines.diagonal {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (1.0, 1.0)],
                BLACK.mix(0.4),
            )))
            .map_err(e)?;
    }
    for (s, (name, points)) in lines.series.iter().enumerate() {
        let color = Palette99::pick(s).to_rgba();
        chart
            .draw_series(std::iter::once(PathElement::new(
                points
                    .iter()
                    .map(|&(x, y)| (x.clamp(0.0, 1.0), y.clamp(0.0, 1.0)))
                    .collect::<Vec<_>>(),
                color.stroke_width(2),
            )))
            .map_err(e)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 14, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}
