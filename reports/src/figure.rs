//! One figure drawn twice, to SVG (inline in the HTML, and for papers) and to PNG, with the shared
//! palette, fonts and drawing helpers.

use std::sync::OnceLock;

use plotters::backend::RGBPixel;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{ReportError, Result};

/// The font of every figure. Embedded so PNG text needs no system font library (the `ab_glyph` backend
/// reads only this); SVG text names the generic `sans-serif` family and the browser picks its own.
static FONT_TTF: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
/// Family name the embedded font is registered under, and that all text styles ask for.
pub(crate) const FONT: &str = "sans-serif";

/// Okabe–Ito colours (colour-blind safe), by role.
pub(crate) mod palette {
    use plotters::style::RGBColor;
    /// Measured values.
    pub(crate) const MEASURED: RGBColor = RGBColor(0x00, 0x72, 0xB2);
    /// Predictions by series compliance.
    pub(crate) const PREDICTED: RGBColor = RGBColor(0xD5, 0x5E, 0x00);
    /// Predictions with the loaded (CCT) correction.
    pub(crate) const PREDICTED_CCT: RGBColor = RGBColor(0xE6, 0x9F, 0x00);
    /// Ground truth of synthetic trials.
    pub(crate) const TRUTH: RGBColor = RGBColor(0x00, 0x00, 0x00);
    /// Nominal values of the robot description.
    pub(crate) const NOMINAL: RGBColor = RGBColor(0x00, 0x9E, 0x73);
    /// Optima.
    pub(crate) const OPTIMUM: RGBColor = RGBColor(0xCC, 0x79, 0xA7);
    /// Secondary series (e.g. series compliance beside the paper's map).
    pub(crate) const SECONDARY: RGBColor = RGBColor(0x56, 0xB4, 0xE9);
    /// Robot links.
    pub(crate) const LINK: RGBColor = RGBColor(0x55, 0x55, 0x55);
    /// Task components x, y, z (displacements).
    pub(crate) const COMPONENT: [RGBColor; 3] = [MEASURED, PREDICTED, NOMINAL];
}

/// A rendered figure.
#[derive(Debug, Clone)]
pub(crate) struct Figure {
    /// File stem, e.g. `robot`.
    pub(crate) name: String,
    /// Heading.
    pub(crate) title: String,
    /// Caption (plain text, escaped where it is written).
    pub(crate) caption: String,
    /// The SVG document.
    pub(crate) svg: String,
    /// The PNG file.
    pub(crate) png: Vec<u8>,
}

/// What the drawing functions return; plotters' errors carry the backend type, so they are boxed here
/// and turned into [`ReportError::Draw`] once per figure.
pub(crate) type DrawResult = std::result::Result<(), Box<dyn std::error::Error + Send + Sync>>;

/// Registers the embedded font once per process.
pub(crate) fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ]
        .into_iter()
        .all(|style| plotters::style::register_font(FONT, style, FONT_TTF).is_ok())
    });
    if ok {
        Ok(())
    } else {
        Err(ReportError::Font {
            bytes: FONT_TTF.len(),
        })
    }
}

/// Draws a figure with both backends. The two closures are the same generic drawing code instantiated
/// for each backend (see [`figure!`](crate::figure!)).
pub(crate) fn render_figure(
    name: &str,
    title: String,
    caption: String,
    (width, height): (u32, u32),
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> DrawResult,
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_, RGBPixel>, Shift>) -> DrawResult,
) -> Result<Figure> {
    ensure_font()?;
    let draw_error = |e: Box<dyn std::error::Error + Send + Sync>| ReportError::Draw {
        figure: name.to_string(),
        message: e.to_string(),
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        let drawn: DrawResult = (|| {
            root.fill(&WHITE)?;
            draw_svg(&root)?;
            root.present()?;
            Ok(())
        })();
        drawn.map_err(draw_error)?;
    }
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(&mut pixels, (width, height))
            .map_err(|e| draw_error(Box::new(e)))?;
        let root = backend.into_drawing_area();
        let drawn: DrawResult = (|| {
            root.fill(&WHITE)?;
            draw_png(&root)?;
            root.present()?;
            Ok(())
        })();
        drawn.map_err(draw_error)?;
    }
    let png = encode_png(&pixels, width, height).map_err(|e| ReportError::Png {
        figure: name.to_string(),
        width,
        height,
        message: e.to_string(),
    })?;
    Ok(Figure {
        name: name.to_string(),
        title,
        caption,
        svg,
        png,
    })
}

fn encode_png(rgb: &[u8], width: u32, height: u32) -> std::result::Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(rgb)?;
        writer.finish()?;
    }
    Ok(out)
}

/// Renders a figure with a drawing function generic over the backend:
/// `figure!(name, title, caption, (w, h), |root| draw(root, &data))`.
macro_rules! figure {
    ($name:expr, $title:expr, $caption:expr, $size:expr, |$root:ident| $body:expr) => {
        $crate::figure::render_figure($name, $title, $caption, $size, |$root| $body, |$root| $body)
    };
}
pub(crate) use figure;

/// Text style of the given size.
pub(crate) fn font(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().into()
}

/// A grid of `count` panels in `cols` columns (rows as needed).
pub(crate) fn panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    count: usize,
    cols: usize,
) -> Vec<DrawingArea<DB, Shift>> {
    let cols = cols.clamp(1, count.max(1));
    let rows = count.max(1).div_ceil(cols);
    root.split_evenly((rows, cols))
        .into_iter()
        .take(count.max(1))
        .collect()
}

/// A padded range around values; a degenerate set gets a unit-wide range so axes always exist.
pub(crate) fn padded_range(values: impl IntoIterator<Item = f64>, pad: f64) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let span = hi - lo;
    let span = if span > 0.0 { span } else { lo.abs().max(1.0) };
    (lo - pad * span)..(hi + pad * span)
}

/// Expands `(x, y)` ranges so that one metre is as long on both axes of a `w × h` px plot.
pub(crate) fn equal_aspect(
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (w, h): (u32, u32),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (w, h) = (f64::from(w.max(1)), f64::from(h.max(1)));
    let (dx, dy) = (x.end - x.start, y.end - y.start);
    let scale = (dx / w).max(dy / h);
    let (cx, cy) = ((x.start + x.end) / 2.0, (y.start + y.end) / 2.0);
    let (hx, hy) = (scale * w / 2.0, scale * h / 2.0);
    ((cx - hx)..(cx + hx), (cy - hy)..(cy + hy))
}

/// Viridis (perceptually uniform, colour-blind safe) at t ∈ [0, 1]; NaN is grey.
pub(crate) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
    ];
    if !t.is_finite() {
        return RGBColor(0xBB, 0xBB, 0xBB);
    }
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let lerp = |p: f64, q: f64| (p + (q - p) * f).round().clamp(0.0, 255.0) as u8;
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// The 2-D chart type of every figure.
pub(crate) type Chart<'a, 'b, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Marker shapes; shape as well as colour tells series apart (also in greyscale print).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    /// Filled circle.
    Circle,
    /// Filled triangle.
    Triangle,
    /// Diagonal cross.
    Cross,
    /// Filled square.
    Square,
}

/// One legend entry's sample.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Key {
    /// A line of the given colour and width.
    Line(RGBColor, u32),
    /// A lighter, thin line (confidence bounds).
    Light(RGBColor),
    /// A marker.
    Marker(RGBColor, Shape),
    /// Text only.
    Text,
}

/// Draws markers at data coordinates.
pub(crate) fn markers<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    points: &[(f64, f64)],
    shape: Shape,
    color: RGBColor,
    size: i32,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let points = points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    match shape {
        Shape::Circle => {
            chart.draw_series(points.map(|p| Circle::new(p, size, color.filled())))?;
        }
        Shape::Triangle => {
            chart.draw_series(points.map(|p| TriangleMarker::new(p, size + 1, color.filled())))?;
        }
        Shape::Cross => {
            chart.draw_series(points.map(|p| Cross::new(p, size, color.stroke_width(2))))?;
        }
        Shape::Square => {
            chart.draw_series(points.map(|p| {
                EmptyElement::at(p) + Rectangle::new([(-size, -size), (size, size)], color.filled())
            }))?;
        }
    }
    Ok(())
}

/// A legend strip: samples and labels laid out left to right, wrapping at the area's width.
pub(crate) fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(Key, String)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = font(15);
    let (width, _) = area.dim_in_pixel();
    let (mut x, mut y) = (12i32, 14i32);
    for (key, label) in entries {
        let (tw, _) = area.estimate_text_size(label, &style)?;
        let needed = 34 + tw as i32 + 22;
        if x + needed > width as i32 && x > 12 {
            x = 12;
            y += 22;
        }
        let needed = if matches!(key, Key::Text) {
            needed - 32
        } else {
            needed
        };
        let text_x = if matches!(key, Key::Text) { x } else { x + 32 };
        match *key {
            Key::Text => {}
            Key::Line(color, w) => {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 26, y)],
                    color.stroke_width(w),
                ))?;
            }
            Key::Light(color) => {
                area.draw(&PathElement::new(
                    vec![(x, y), (x + 26, y)],
                    color.mix(0.45).stroke_width(2),
                ))?;
            }
            Key::Marker(color, shape) => {
                let c = (x + 13, y);
                match shape {
                    Shape::Circle => area.draw(&Circle::new(c, 5, color.filled()))?,
                    Shape::Triangle => area.draw(&TriangleMarker::new(c, 6, color.filled()))?,
                    Shape::Cross => area.draw(&Cross::new(c, 5, color.stroke_width(2)))?,
                    Shape::Square => area.draw(&Rectangle::new(
                        [(c.0 - 5, c.1 - 5), (c.0 + 5, c.1 + 5)],
                        color.filled(),
                    ))?,
                }
            }
        }
        area.draw(&Text::new(label.clone(), (text_x, y - 8), style.clone()))?;
        x += needed;
    }
    Ok(())
}

/// A caption-styled note inside an area (e.g. "no load data").
pub(crate) fn note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        text.to_string(),
        (w as i32 / 2, h as i32 / 2),
        font(16).pos(Pos::new(HPos::Center, VPos::Center)),
    ))?;
    Ok(())
}

/// Tick labels with as many decimals as the tick spacing needs (plotters' default prints `35000.0` and
/// `-0.0`).
pub(crate) fn ticks(range: &std::ops::Range<f64>) -> impl Fn(&f64) -> String + use<> {
    let step = ((range.end - range.start).abs() / 10.0).max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 6.0) as usize;
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        if s.parse::<f64>().is_ok_and(|x| x == 0.0) {
            "0".into()
        } else {
            s.replace('-', "−")
        }
    }
}

/// The axes of a chart in the house style: units in the descriptions, a faint grid or none.
pub(crate) fn mesh<DB: DrawingBackend>(
    chart: &mut Chart<'_, '_, DB>,
    x_desc: &str,
    y_desc: &str,
    grid: bool,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (xf, yf) = (ticks(&chart.x_range()), ticks(&chart.y_range()));
    let mut m = chart.configure_mesh();
    m.light_line_style(TRANSPARENT)
        .bold_line_style(BLACK.mix(0.1))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style(font(13))
        .axis_desc_style(font(14));
    if !grid {
        m.disable_mesh();
    }
    m.draw()?;
    Ok(())
}
