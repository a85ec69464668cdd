//! Plots of `gcnloc eval --plots <dir>` (plotters, PNG and SVG): grouped bar charts of
//! top-1 accuracy. Text is drawn with the bundled DejaVu Sans Mono (assets/, its licence
//! beside it), so no system font library is needed.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

use crate::score::{Detail, Row};
use crate::BoxError;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");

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

/// Draws into an RGB buffer and writes it as PNG with the `image` crate the rest of gcnloc
/// uses (plotters' own encoder would build a second, older `image`).
fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<(), BoxError> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    draw(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())
        .map_err(|e| format!("{}: {e}", path.display()))?;
    image::save_buffer(path, &rgb, size.0, size.1, image::ColorType::Rgb8)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(())
}

/// Writes `<stem>.png` and `<stem>.svg`.
pub fn bar_chart(stem: &Path, bars: &Bars) -> Result<(), BoxError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    write_png(&png, SIZE, |area| draw(area, bars))?;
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
    write_png(&png, size, |area| draw_lines(area, lines))?;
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

/// A short name of a season for plots: the last folder of its spec.
fn short(spec: &str) -> String {
    let path = spec.split_once(':').map_or(spec, |(_, p)| p);
    let path = path.split(',').next().unwrap_or(path);
    let name = std::path::Path::new(path)
        .file_name()
        .map_or_else(|| path.to_string(), |f| f.to_string_lossy().into_owned());
    // Safe in a file name (a dot would be taken for an extension).
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// The figures of an eval's rows in `dir` (PNG and SVG): fig_h (top-1 per season pair and
/// method), fig_i (SVSL with and without edges), ablation_features (node features),
/// per_class_<map>_<query> (top-1 per place class along the route), and per pair the
/// precision–recall curves and reliability diagrams of the plotted methods.
pub fn eval_plots(dir: &std::path::Path, rows: &[Row], details: &[Detail]) -> Result<(), BoxError> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut pairs: Vec<(String, String)> = Vec::new();
    for r in rows {
        let p = (r.map.clone(), r.query.clone());
        if !pairs.contains(&p) {
            pairs.push(p);
        }
    }
    let groups: Vec<String> = pairs
        .iter()
        .map(|(m, q)| format!("{} → {}", short(m), short(q)))
        .collect();
    let top1 = |method: &str| -> Vec<f64> {
        pairs
            .iter()
            .map(|(m, q)| {
                rows.iter()
                    .find(|r| &r.map == m && &r.query == q && r.method == method)
                    .map_or(0.0, |r| r.top1)
            })
            .collect()
    };
    let mut methods: Vec<String> = Vec::new();
    for r in rows {
        if !methods.contains(&r.method) {
            methods.push(r.method.clone());
        }
    }
    let chart = |file: &str, title: &str, keep: &dyn Fn(&str) -> bool| -> Result<(), BoxError> {
        bar_chart(
            &dir.join(file),
            &Bars {
                title: title.into(),
                y_label: "top-1 accuracy".into(),
                groups: groups.clone(),
                series: methods
                    .iter()
                    .filter(|m| keep(m))
                    .map(|m| (m.clone(), top1(m)))
                    .collect(),
            },
        )
    };
    chart("fig_h", "Top-1 per season pair (map → query)", &|m| {
        !m.contains('+') && m != "gcn-svsl-noedges"
    })?;
    chart("fig_i", "SVSL graphs with and without edges", &|m| {
        m.starts_with("gcn-svsl")
    })?;
    chart(
        "ablation_features",
        "Node features of the student (MVIL, K = 3)",
        &|m| m == "gcn-mvil-k3" || m.starts_with("gcn-mvil-k3+feat="),
    )?;
    // The details of one (map, query) pair.
    let of_pair = |m: &String, q: &String| -> Vec<&Detail> {
        details
            .iter()
            .filter(|d| &d.map == m && &d.query == q)
            .collect()
    };
    for (m, q) in &pairs {
        let ds = of_pair(m, q);
        let classes = ds.iter().map(|d| d.classes).max().unwrap_or(0);
        let series = ds
            .iter()
            .map(|d| {
                let mut hit = vec![(0usize, 0usize); classes];
                for (t, p) in &d.answers {
                    if let Some(t) = t {
                        let h = &mut hit[*t as usize];
                        h.1 += 1;
                        h.0 += (p == t) as usize;
                    }
                }
                let acc = hit
                    .iter()
                    .map(|(c, n)| if *n > 0 { *c as f64 / *n as f64 } else { 0.0 })
                    .collect();
                (d.method.clone(), acc)
            })
            .collect();
        bar_chart(
            &dir.join(format!("per_class_{}_{}", short(m), short(q))),
            &Bars {
                title: format!(
                    "Top-1 per place class along the route, {} → {}",
                    short(m),
                    short(q)
                ),
                y_label: "top-1 accuracy".into(),
                groups: (0..classes).map(|c| c.to_string()).collect(),
                series,
            },
        )?;
    }
    // Precision–recall of every method on one figure, and how its confidence compares with
    // its accuracy (reliability), per pair.
    for (m, q) in &pairs {
        let ds = of_pair(m, q);
        let pr = |d: &Detail| {
            let pts = d.confidence.curve.iter().map(|&(_, r, p)| (r, p)).collect();
            (format!("{} (AP {:.3})", d.method, d.confidence.ap), pts)
        };
        let reliability = |d: &Detail| {
            let b = &d.confidence.reliability;
            let pts = b.iter().map(|b| (b.confidence, b.accuracy)).collect();
            (format!("{} (ECE {:.3})", d.method, d.confidence.ece), pts)
        };
        type Series<'a> = &'a dyn Fn(&Detail) -> (String, Vec<(f64, f64)>);
        let charts: [(&str, &str, &str, &str, Series, bool); 2] = [
            ("pr", "Precision–recall", "recall", "precision", &pr, false),
            (
                "reliability",
                "Reliability",
                "confidence",
                "accuracy",
                &reliability,
                true,
            ),
        ];
        for (file, title, x, y, series, diagonal) in charts {
            line_chart(
                &dir.join(format!("{file}_{}_{}", short(m), short(q))),
                &Lines {
                    title: format!("{title}, {} → {}", short(m), short(q)),
                    x_label: x.into(),
                    y_label: y.into(),
                    series: ds.iter().map(|d| series(d)).collect(),
                    diagonal,
                },
            )?;
        }
    }
    eprintln!("eval: plots in {}", dir.display());
    Ok(())
}
