//! Line charts as SVG and PNG (plotters), with an embedded font so PNG text renders on machines
//! without fonts.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use crate::error::Error;

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped with psonn; a failure would leave text out.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Why a canvas could not be drawn or encoded: plotters' error for that canvas (its type
/// differs per backend) or the PNG encoder's.
type DrawError = Box<dyn std::error::Error + Send + Sync>;

/// A named series of (x, y) points.
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

/// A chart to draw.
pub struct Chart<'a> {
    /// Title.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// The lines.
    pub series: &'a [Series],
    /// Logarithmic y axis.
    pub log_y: bool,
    /// Each value held until the next point (a best so far, as the service's page draws it),
    /// never a slope between two of them.
    pub step: bool,
}

const COLOURS: [RGBColor; 4] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
];

/// `points` as steps: each value held until the next point's x, then the jump.
fn steps(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(2 * points.len());
    for (k, &(x, y)) in points.iter().enumerate() {
        if k > 0 {
            out.push((x, points[k - 1].1));
        }
        out.push((x, y));
    }
    out
}

/// A point the axes can hold: finite, and positive on a log axis.
fn drawable((x, y): (f64, f64), log_y: bool) -> bool {
    x.is_finite() && y.is_finite() && (!log_y || y > 0.0)
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    chart: &Chart,
) -> Result<(), DrawError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let points = chart.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    // Points that are not numbers (a diverged run) are left out of the axes and the lines.
    for &(x, y) in points.filter(|p| drawable(**p, chart.log_y)) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err("nothing to plot".into());
    }
    // A log axis over less than a decade has one tick label or none: linear reads better there.
    let log_y = chart.log_y && y1 >= 10.0 * y0;
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = if log_y {
        0.0
    } else {
        0.05 * (y1 - y0).max(1e-12)
    };
    // Headroom above the data for the legend (in the upper right corner), a line a series, so
    // the legend covers no part of a curve.
    let legend_rows = chart.series.len() as f64;
    let (y0, y1) = if log_y {
        (y0 * 0.8, y1 * 1.25 * (y1 / y0).powf(0.08 * legend_rows))
    } else {
        (
            y0 - pad,
            y1 + pad + 0.08 * legend_rows * (y1 - y0).max(1e-12),
        )
    };
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(chart.title, ("sans-serif", 24))
        .margin(12)
        .margin_right(36)
        .x_label_area_size(50)
        .y_label_area_size(90);
    let style = |i: usize| COLOURS[i % COLOURS.len()].stroke_width(2);
    macro_rules! body {
        ($ctx:expr) => {{
            let mut ctx = $ctx;
            ctx.configure_mesh()
                .x_desc(chart.x_label)
                .y_desc(chart.y_label)
                .x_labels(8)
                .y_labels(8)
                .x_label_formatter(&|v| tick_label(*v))
                .y_label_formatter(&|v| tick_label(*v))
                .label_style(("sans-serif", 18))
                .axis_desc_style(("sans-serif", 18))
                .draw()?;
            for (i, s) in chart.series.iter().enumerate() {
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|&p| drawable(p, chart.log_y))
                    .collect();
                let pts = if chart.step { steps(&pts) } else { pts };
                ctx.draw_series(LineSeries::new(pts, style(i)))?
                    .label(s.name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style(i)));
            }
            ctx.configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 16))
                .draw()?;
        }};
    }
    if log_y {
        body!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?);
    } else {
        body!(builder.build_cartesian_2d(x0..x1, y0..y1)?);
    }
    root.present()?;
    Ok(())
}

/// A tick's label: integers without a decimal point, other values to four significant digits
/// without trailing zeros (`0.3`, not `0.30000000000000004`), very small or large ones as
/// `2e-5`.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    if v.fract() == 0.0 && v.abs() < 1e7 {
        return format!("{}", v as i64);
    }
    let magnitude = v.abs().log10().floor();
    if (-3.0..7.0).contains(&magnitude) {
        let decimals = (3.0 - magnitude).max(0.0) as usize;
        let text = format!("{v:.decimals$}");
        let text = text.trim_end_matches('0').trim_end_matches('.');
        return text.to_string();
    }
    let text = format!("{v:.3e}");
    let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
    let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
    format!("{mantissa}e{exponent}")
}

/// Draws with `$draw(root)` on an SVG and a bitmap canvas of 900 × 500 and writes
/// `<stem>.svg` and `<stem>.png`; `$draw` is generic over the backend, hence a macro.
macro_rules! write_svg_and_png {
    ($stem:expr, $draw:expr) => {{
        register_font();
        let stem: &Path = $stem;
        let failed = |path: &Path, cause: DrawError| Error::Output {
            path: path.to_path_buf(),
            source: std::io::Error::other(cause),
        };
        let svg = stem.with_extension("svg");
        let mut text = String::new();
        $draw(SVGBackend::with_string(&mut text, (900, 500)).into_drawing_area())
            .map_err(|e| failed(&svg, e))?;
        crate::report::output::write_atomic(&svg, text.as_bytes())?;
        let png = stem.with_extension("png");
        let mut pixels = vec![0u8; 900 * 500 * 3];
        $draw(BitMapBackend::with_buffer(&mut pixels, (900, 500)).into_drawing_area())
            .map_err(|e| failed(&png, e))?;
        let mut encoded = Vec::new();
        image_png(&pixels, 900, 500, &mut encoded).map_err(|e| failed(&png, e))?;
        crate::report::output::write_atomic(&png, &encoded)
    }};
}

/// Writes `<stem>.svg` and `<stem>.png` (900 × 500).
pub fn write(stem: &Path, chart: &Chart) -> Result<(), Error> {
    write_svg_and_png!(stem, |root| draw(root, chart))
}

/// The chart as SVG text (900 × 500), for a page that draws it live.
pub fn svg(chart: &Chart) -> Result<String, Error> {
    register_font();
    let mut text = String::new();
    draw(
        SVGBackend::with_string(&mut text, (900, 500)).into_drawing_area(),
        chart,
    )
    .map_err(|e| Error::Output {
        path: "<svg>".into(),
        source: std::io::Error::other(e),
    })?;
    Ok(text)
}

fn image_png(rgb: &[u8], w: u32, h: u32, out: &mut Vec<u8>) -> Result<(), DrawError> {
    use image::ImageEncoder;
    image::codecs::png::PngEncoder::new(out).write_image(rgb, w, h, image::ColorType::Rgb8)?;
    Ok(())
}

/// A heatmap of `values[row][column]` (None: no data), rows `y_labels`, columns `x_labels`, as
/// `<stem>.svg` and `<stem>.png`; darker is lower (as on the service's page: a lower E_T is the
/// better), each cell labelled with its value, and the scale from lowest to highest beside it.
///
/// One drawing in plotters' builder style, for both back ends in one closure: split, it would
/// pass the chart's coordinate system and style between functions for no gain in clarity.
pub fn heatmap(
    stem: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_labels: &[String],
    y_labels: &[String],
    values: &[Vec<Option<f64>>],
) -> Result<(), Error> {
    fn draw_map<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        title: &str,
        x_label: &str,
        y_label: &str,
        xl: &[String],
        yl: &[String],
        v: &[Vec<Option<f64>>],
    ) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let (width, height) = root.dim_in_pixel();
        let (root, scale) = root.split_horizontally(width.saturating_sub(SCALE_WIDTH));
        let all: Vec<f64> = v
            .iter()
            .flatten()
            .flatten()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        let (lo, hi) = all
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let (nx, ny) = (xl.len().max(1), yl.len().max(1));
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())?;
        let label = |names: &[String], v: &SegmentValue<usize>| match v {
            SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .x_labels(nx)
            .y_labels(ny)
            .x_label_formatter(&|v| label(xl, v))
            .y_label_formatter(&|v| label(yl, v))
            .label_style(("sans-serif", 14))
            .draw()?;
        for (r, row) in v.iter().enumerate() {
            for (c, cell) in row.iter().enumerate() {
                let Some(x) = cell else { continue };
                let f = if hi > lo { (x - lo) / (hi - lo) } else { 0.5 };
                chart.draw_series(std::iter::once(Rectangle::new(
                    [
                        (SegmentValue::Exact(c), SegmentValue::Exact(r)),
                        (SegmentValue::Exact(c + 1), SegmentValue::Exact(r + 1)),
                    ],
                    shade(f).filled(),
                )))?;
                chart.draw_series(std::iter::once(Text::new(
                    format!("{x:.4}"),
                    (SegmentValue::CenterOf(c), SegmentValue::CenterOf(r)),
                    ("sans-serif", 14),
                )))?;
            }
        }
        // The scale: lowest (darkest) at the top, highest at the bottom.
        if all.is_empty() {
            return Ok(root.present()?);
        }
        let (top, bottom) = (60i32, height as i32 - 60);
        let steps = 24;
        for k in 0..steps {
            let y = |k: i32| top + (bottom - top) * k / steps;
            scale.draw(&Rectangle::new(
                [(10, y(k)), (30, y(k + 1))],
                shade(f64::from(k) / f64::from(steps - 1)).filled(),
            ))?;
        }
        let text = ("sans-serif", 13).into_font();
        scale.draw(&Text::new(tick_label(lo), (34, top), text.clone()))?;
        scale.draw(&Text::new(tick_label(hi), (34, bottom - 12), text.clone()))?;
        scale.draw(&Text::new("lower", (4, top - 30), text.clone()))?;
        scale.draw(&Text::new("higher", (4, bottom + 8), text))?;
        root.present()?;
        Ok(())
    }
    /// Width of the scale beside the map, in pixels.
    const SCALE_WIDTH: u32 = 90;
    /// The fill of a cell at `f` of the way from the lowest value (0: darkest) to the highest.
    fn shade(f: f64) -> RGBColor {
        let s = (50.0 + 180.0 * f.clamp(0.0, 1.0)) as u8;
        RGBColor(s, s, 255)
    }
    write_svg_and_png!(stem, |root| draw_map(
        root, title, x_label, y_label, x_labels, y_labels, values
    ))
}

#[cfg(test)]
mod tests {
    use super::{steps, tick_label};

    #[test]
    fn a_best_so_far_is_held_until_the_next_point_then_jumps() {
        assert_eq!(
            steps(&[(0.0, 3.0), (1.0, 2.0), (3.0, 1.0)]),
            [(0.0, 3.0), (1.0, 3.0), (1.0, 2.0), (3.0, 2.0), (3.0, 1.0)]
        );
        assert_eq!(steps(&[(2.0, 5.0)]), [(2.0, 5.0)]);
    }

    #[test]
    fn tick_labels_are_short_and_integers_have_no_decimal_point() {
        assert_eq!(tick_label(0.30000000000000004), "0.3");
        assert_eq!(tick_label(20000.0), "20000");
        assert_eq!(tick_label(500.0), "500");
        assert_eq!(tick_label(0.001), "0.001");
        assert_eq!(tick_label(0.0002), "2e-4");
        assert_eq!(tick_label(1.25), "1.25");
        assert_eq!(tick_label(3.0e-7), "3e-7");
        assert_eq!(tick_label(0.0), "0");
    }
}
