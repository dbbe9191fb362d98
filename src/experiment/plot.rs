//! SVG plots with plotters: every plot has a title, axis labels with units and a legend.
//!
//! Axis ranges are guarded ([`axis_range`]): only finite values (positive on log axes) count, a log
//! axis spans at most [`MAX_DECADES`] decades (the top ones; the points below are left out and
//! the title says how many), a linear axis at most `[-1e300, 1e300]`, and a degenerate range is
//! widened. A plot that still fails (an error or a panic in the plotting library) does not fail
//! the report: [`draw`] writes a placeholder SVG that says why, and the failure becomes a warning
//! appended to report.md ([`finish_report`]).

use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// a line with a marker at each point
    LinePoints,
    /// a dashed line (reference slopes, bounds)
    Dashed,
    /// markers only
    Points,
    /// a plain line
    Line,
}

/// One series.
#[derive(Clone, Debug)]
pub struct Series {
    /// legend text
    pub label: String,
    /// data points (x, y)
    pub points: Vec<(f64, f64)>,
    /// drawing
    pub kind: Kind,
    /// colour index (see [`color`])
    pub color: usize,
}

/// Axis scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scale {
    /// linear, range from the data
    Linear,
    /// logarithmic, range from the positive data
    Log,
    /// linear with a given range
    Fixed(f64, f64),
}

/// A plot.
#[derive(Clone, Debug)]
pub struct Plot {
    /// title
    pub title: String,
    /// x label with unit
    pub xlabel: String,
    /// y label with unit
    pub ylabel: String,
    /// x scale
    pub x: Scale,
    /// y scale
    pub y: Scale,
    /// series
    pub series: Vec<Series>,
}

impl Plot {
    /// A plot with both axes logarithmic (work-precision, error against step, stability maps).
    pub fn log_log(title: String, xlabel: String, ylabel: String, series: Vec<Series>) -> Plot {
        Plot {
            title,
            xlabel,
            ylabel,
            x: Scale::Log,
            y: Scale::Log,
            series,
        }
    }
}

/// A stable colour for index `i` (integrators use their index in `INTEGRATORS`).
pub fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 12] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
        RGBColor(188, 189, 34),
        RGBColor(60, 60, 60),
        RGBColor(127, 127, 127),
        RGBColor(0, 0, 128),
    ];
    C[i % C.len()]
}

/// A log axis spans at most this many decades.
pub const MAX_DECADES: f64 = 40.0;

/// Values of a linear axis are kept within +-this.
pub const MAX_LINEAR: f64 = 1e300;

/// The drawn range of an axis of `scale` over the values `vals` (see the module documentation):
/// always finite, `lo < hi`, positive on a log axis, at most [`MAX_DECADES`] decades.
pub fn axis_range(vals: impl Iterator<Item = f64>, scale: Scale) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in vals {
        let usable = match scale {
            Scale::Log => (1e-300..=1e300).contains(&v),
            _ => v.is_finite() && v.abs() <= MAX_LINEAR,
        };
        if !usable {
            continue;
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    match scale {
        Scale::Fixed(a, b) if a.is_finite() && b.is_finite() && a < b && b - a < f64::INFINITY => (a, b),
        Scale::Fixed(..) => axis_range(std::iter::empty(), Scale::Linear),
        Scale::Log => {
            if !lo.is_finite() {
                (0.1, 10.0)
            } else if hi / lo < 1.0001 {
                (lo / 10.0, hi * 10.0)
            } else {
                let lo = lo.max(hi / 10f64.powf(MAX_DECADES));
                let pad = (hi / lo).powf(0.05);
                (lo / pad, hi * pad)
            }
        }
        Scale::Linear => {
            if !lo.is_finite() {
                (0.0, 1.0)
            } else if hi - lo <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
                let d = if lo == 0.0 {
                    1.0
                } else {
                    (0.1 * lo.abs()).max(1e-300)
                };
                (lo - d, hi + d)
            } else {
                let pad = 0.05 * (hi - lo);
                (lo - pad, hi + pad)
            }
        }
    }
}

fn fmt_log(v: &f64) -> String {
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        format!("1e{}", e.round() as i64)
    } else {
        let m = v / 10f64.powf(e.floor());
        if (m - 2.0).abs() < 1e-6 || (m - 5.0).abs() < 1e-6 {
            format!("{}e{}", m.round() as i64, e.floor() as i64)
        } else {
            String::new()
        }
    }
}

/// The legend, drawn beside the chart: one entry per series with a label.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    p: &Plot,
) -> Result<(), String> {
    let font = ("sans-serif", 13).into_font();
    let mut y = 60;
    for s in p.series.iter().filter(|s| !s.label.is_empty()) {
        let c = color(s.color);
        let style = ShapeStyle {
            color: c.to_rgba(),
            filled: true,
            stroke_width: 2,
        };
        match s.kind {
            Kind::Dashed => {
                let thin = ShapeStyle {
                    color: c.to_rgba(),
                    filled: false,
                    stroke_width: 1,
                };
                for k in 0..3 {
                    area.draw(&PathElement::new(vec![(8 + 10 * k, y), (14 + 10 * k, y)], thin))
                        .map_err(|e| e.to_string())?;
                }
            }
            Kind::Points => area
                .draw(&Circle::new((20, y), 3, style))
                .map_err(|e| e.to_string())?,
            Kind::Line => area
                .draw(&PathElement::new(vec![(6, y), (34, y)], style))
                .map_err(|e| e.to_string())?,
            Kind::LinePoints => {
                area.draw(&PathElement::new(vec![(6, y), (34, y)], style))
                    .map_err(|e| e.to_string())?;
                area.draw(&Circle::new((20, y), 3, style))
                    .map_err(|e| e.to_string())?;
            }
        }
        // wrap long labels at about 30 characters
        let mut line = String::new();
        let mut lines = Vec::new();
        for w in s.label.split(' ') {
            if !line.is_empty() && line.len() + w.len() > 30 {
                lines.push(std::mem::take(&mut line));
            }
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(w);
        }
        lines.push(line);
        for (k, l) in lines.iter().enumerate() {
            area.draw(&Text::new(l.clone(), (42, y - 7 + 16 * k as i32), font.clone()))
                .map_err(|e| e.to_string())?;
        }
        y += 16 * lines.len() as i32 + 8;
    }
    Ok(())
}

fn fmt_lin(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.2e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

macro_rules! draw_chart {
    ($root:expr, $p:expr, $xr:expr, $yr:expr, $xf:expr, $yf:expr, $clip:expr) => {{
        let err = |e: &dyn std::fmt::Display| e.to_string();
        let mut chart = ChartBuilder::on(&$root)
            .caption(&$p.title, ("sans-serif", 20))
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(85)
            .build_cartesian_2d($xr, $yr)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc($p.xlabel.as_str())
            .y_desc($p.ylabel.as_str())
            .x_label_formatter(&$xf)
            .y_label_formatter(&$yf)
            .axis_desc_style(("sans-serif", 16))
            .label_style(("sans-serif", 13))
            .x_labels(10)
            .y_labels(10)
            .light_line_style(TRANSPARENT)
            .bold_line_style(RGBColor(225, 225, 225))
            .draw()
            .map_err(|e| err(&e))?;
        for s in &$p.series {
            let c = color(s.color);
            let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| $clip(p)).collect();
            if pts.is_empty() {
                continue;
            }
            let style = ShapeStyle {
                color: c.to_rgba(),
                filled: true,
                stroke_width: 2,
            };
            match s.kind {
                Kind::Line | Kind::LinePoints => {
                    if pts.len() > 1 {
                        chart
                            .draw_series(LineSeries::new(pts.clone(), style))
                            .map_err(|e| err(&e))?;
                    }
                    if s.kind == Kind::LinePoints || pts.len() == 1 {
                        chart
                            .draw_series(pts.iter().map(|p| Circle::new(*p, 3, style)))
                            .map_err(|e| err(&e))?;
                    }
                }
                Kind::Dashed => {
                    let thin = ShapeStyle {
                        color: c.to_rgba(),
                        filled: false,
                        stroke_width: 1,
                    };
                    if pts.len() > 1 {
                        chart
                            .draw_series(DashedLineSeries::new(pts.clone(), 6, 4, thin))
                            .map_err(|e| err(&e))?;
                    }
                }
                Kind::Points => {
                    chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 3, style)))
                        .map_err(|e| err(&e))?;
                }
            }
        }
    }};
}

/// The font every plot uses (DejaVu Sans, shipped in `assets/fonts/` with its licence): plotters
/// measures and, for PNG, rasterises text with it, so plots look the same on every machine and
/// need no system fonts.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    ONCE.get_or_init(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            plotters::style::register_font("sans-serif", style, FONT)
                .map_err(|_| "invalid built-in font".to_string())?;
        }
        Ok(())
    })
    .clone()
}

thread_local! {
    static ALSO_PNG: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// While the guard lives, [`draw`] on this thread also writes a PNG beside each SVG
/// (`[plot] png = true` in an experiment file).
pub struct PngGuard(bool);

/// Turns PNG output on or off for the plots drawn on this thread until the guard is dropped.
pub fn png_while(on: bool) -> PngGuard {
    PngGuard(ALSO_PNG.with(|c| c.replace(on)))
}

impl Drop for PngGuard {
    fn drop(&mut self) {
        ALSO_PNG.with(|c| c.set(self.0));
    }
}

const SIZE: (u32, u32) = (1060, 580);

fn render<DB: DrawingBackend>(
    root_all: DrawingArea<DB, plotters::coord::Shift>,
    p: &Plot,
) -> Result<(), String> {
    let (x0, x1) = axis_range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.0)), p.x);
    let (y0, y1) = axis_range(p.series.iter().flat_map(|s| s.points.iter().map(|q| q.1)), p.y);
    let inside = move |q: &(f64, f64)| {
        q.0.is_finite() && q.1.is_finite() && q.0 >= x0 && q.0 <= x1 && q.1 >= y0 && q.1 <= y1
    };
    let left_out = p
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|q| q.0.is_finite() && q.1.is_finite() && !inside(q))
        .count();
    let titled;
    let p = if left_out > 0 {
        titled = Plot {
            title: format!("{} ({left_out} points outside the axis range not drawn)", p.title),
            ..p.clone()
        };
        &titled
    } else {
        p
    };
    root_all.fill(&WHITE).map_err(|e| e.to_string())?;
    let (root, legend) = root_all.split_horizontally(800);
    draw_legend(&legend, p).map_err(|e| e.to_string())?;
    let xlog = p.x == Scale::Log;
    let ylog = p.y == Scale::Log;
    match (xlog, ylog) {
        (true, true) => draw_chart!(
            root,
            p,
            (x0..x1).log_scale(),
            (y0..y1).log_scale(),
            fmt_log,
            fmt_log,
            inside
        ),
        (true, false) => draw_chart!(root, p, (x0..x1).log_scale(), y0..y1, fmt_log, fmt_lin, inside),
        (false, true) => draw_chart!(root, p, x0..x1, (y0..y1).log_scale(), fmt_lin, fmt_log, inside),
        (false, false) => draw_chart!(root, p, x0..x1, y0..y1, fmt_lin, fmt_lin, inside),
    }
    root_all.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws `p` into the SVG file `path` (and, under [`png_while`]`(true)`, into the PNG file beside
/// it, same name with `.png`).
///
/// A plot that fails is not an error: the SVG then says why, the failure is kept as a warning
/// for [`finish_report`], and `Ok` is returned. `Err` only when not even that file can be written.
pub fn draw(path: &Path, p: &Plot) -> Result<(), String> {
    let attempt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| draw_plot(path, p)));
    let why = match attempt {
        Ok(Ok(())) => return Ok(()),
        Ok(Err(e)) => e,
        Err(panic) => panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "the plotting library panicked".into()),
    };
    let name = path
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().to_string());
    WARNINGS.with(|w| {
        w.borrow_mut()
            .push(format!("the plot {name} (\"{}\") failed: {why}", p.title))
    });
    let svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"80\"><text x=\"10\" y=\"40\" font-family=\"sans-serif\" font-size=\"14\">{}: the plot failed: {}</text></svg>\n",
        SIZE.0,
        xml_escape(&p.title),
        xml_escape(&why)
    );
    std::fs::write(path, svg).map_err(|e| format!("{}: {e}", path.display()))
}

thread_local! {
    static WARNINGS: std::cell::RefCell<Vec<String>> = const { std::cell::RefCell::new(Vec::new()) };
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Ends a report written into `dir` with `result`: the failed plots of this thread (and a failed
/// report) become a "Warnings" section at the end of report.md and lines on stderr; they never
/// fail the experiment, whose results are already written.
pub fn finish_report(dir: &Path, result: Result<(), String>) {
    let mut warnings = WARNINGS.with(|w| std::mem::take(&mut *w.borrow_mut()));
    if let Err(e) = result {
        warnings.push(format!("the report could not be completed: {e}"));
    }
    if warnings.is_empty() {
        return;
    }
    let mut md = String::from("\n## Warnings\n\n");
    for w in &warnings {
        eprintln!("stiffbench: warning: {w}");
        md += &format!("- {w}\n");
    }
    use std::io::Write;
    let appended = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("report.md"))
        .and_then(|mut f| f.write_all(md.as_bytes()));
    if let Err(e) = appended {
        eprintln!("stiffbench: warning: report.md: {e}");
    }
}

fn draw_plot(path: &Path, p: &Plot) -> Result<(), String> {
    register_font()?;
    render(SVGBackend::new(path, SIZE).into_drawing_area(), p)?;
    if ALSO_PNG.with(|c| c.get()) {
        let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
        render(BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area(), p)?;
        write_png(&path.with_extension("png"), &rgb, SIZE).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

fn write_png(path: &Path, rgb: &[u8], (w, h): (u32, u32)) -> std::io::Result<()> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(std::io::Error::other)?;
    writer.write_image_data(rgb).map_err(std::io::Error::other)?;
    writer.finish().map_err(std::io::Error::other)
}
