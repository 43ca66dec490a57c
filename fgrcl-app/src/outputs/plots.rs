//! Figures of panels (small multiples) and horizontal bar charts with error bars, each written
//! as SVG and PNG (plotters; text in the PNG drawn with the bundled DejaVu Sans, so no system
//! font is needed).

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bundled font is a valid TrueType file; failure leaves text undrawn, not a panic.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const COLORS: [RGBColor; 14] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
    RGBColor(0, 0, 128),
    RGBColor(128, 64, 0),
    RGBColor(0, 128, 128),
];

pub fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

pub const GREY: RGBColor = RGBColor(150, 150, 150);

#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Solid,
    Dashed,
    /// A filled area under the line (a count per keyframe).
    Area,
}

pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub style: Style,
    /// A circle at the first point and a cross at the last.
    pub ends: bool,
}

pub struct Panel {
    pub title: String,
    pub series: Vec<Series>,
}

pub struct Figure {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub panels: Vec<Panel>,
    /// Equal scales on both axes (trajectories).
    pub equal_axes: bool,
    /// Counts: the y axis starts at 0 and shows whole numbers only.
    pub integer_y: bool,
}

type PlotResult = Result<(), String>;

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

type Bounds = (f64, f64, f64, f64);

/// The padded bounds of every finite point of every panel (one scale for all panels).
fn bounds(f: &Figure) -> Bounds {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in f
        .panels
        .iter()
        .flat_map(|p| &p.series)
        .flat_map(|s| &s.points)
    {
        if x.is_finite() && y.is_finite() {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    }
    if !b.0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    if f.integer_y {
        return (b.0, b.1, 0.0, (b.3.max(1.0) + 0.5).ceil());
    }
    let pad = |lo: f64, hi: f64| {
        let w = (hi - lo).max(1e-6);
        (lo - 0.05 * w, hi + 0.05 * w)
    };
    let (x0, x1) = pad(b.0, b.1);
    let (y0, y1) = pad(b.2, b.3);
    (x0, x1, y0, y1)
}

/// Widens the shorter side so that a metre is as long on both axes.
fn equalize(b: Bounds, pixels: (u32, u32)) -> Bounds {
    let (mut x0, mut x1, mut y0, mut y1) = b;
    let (w, h) = (x1 - x0, y1 - y0);
    let aspect = pixels.0 as f64 / pixels.1.max(1) as f64;
    if w / h < aspect {
        let nw = h * aspect;
        x0 -= 0.5 * (nw - w);
        x1 += 0.5 * (nw - w);
    } else {
        let nh = w / aspect;
        y0 -= 0.5 * (nh - h);
        y1 += 0.5 * (nh - h);
    }
    (x0, x1, y0, y1)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    f: &Figure,
    p: &Panel,
    b: Bounds,
) -> PlotResult
where
    DB::ErrorType: 'static,
{
    let b = if f.equal_axes {
        let (w, h) = area.dim_in_pixel();
        equalize(b, (w.saturating_sub(70), h.saturating_sub(75)))
    } else {
        b
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(b.0..b.1, b.2..b.3)
        .map_err(err)?;
    let whole = |v: &f64| {
        if (v - v.round()).abs() < 1e-9 {
            format!("{v:.0}")
        } else {
            String::new()
        }
    };
    let plain = |v: &f64| format!("{v}");
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(f.x_label.as_str())
        .y_desc(f.y_label.as_str())
        .light_line_style(WHITE)
        .label_style(("sans-serif", 12));
    if f.integer_y {
        mesh.y_labels((b.3 as usize + 1).min(11))
            .y_label_formatter(&whole);
    } else {
        mesh.y_label_formatter(&plain);
    }
    mesh.draw().map_err(err)?;
    for s in &p.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        let c = s.color;
        let width = if s.style == Style::Dashed { 1 } else { 2 };
        let drawn = match s.style {
            Style::Solid => chart.draw_series(LineSeries::new(pts.clone(), c.stroke_width(2))),
            Style::Dashed => {
                chart.draw_series(DashedLineSeries::new(pts.clone(), 6, 4, c.stroke_width(1)))
            }
            Style::Area => chart.draw_series(
                AreaSeries::new(pts.clone(), 0.0, c.mix(0.35)).border_style(c.stroke_width(1)),
            ),
        }
        .map_err(err)?;
        let anno = drawn.label(s.name.as_str());
        match s.style {
            Style::Solid => anno.legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            }),
            // Two dashes, as drawn.
            Style::Dashed => anno.legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (7, 0)], c.stroke_width(width))
                    + PathElement::new(vec![(12, 0), (19, 0)], c.stroke_width(width))
            }),
            Style::Area => anno.legend(move |(x, y)| {
                Rectangle::new([(x, y - 4), (x + 20, y + 4)], c.mix(0.35).filled())
            }),
        };
        if s.ends {
            if let (Some(&a), Some(&z)) = (pts.first(), pts.last()) {
                chart
                    .draw_series([Circle::new(a, 5, c.filled())])
                    .map_err(err)?;
                chart
                    .draw_series([Cross::new(z, 6, c.stroke_width(3))])
                    .map_err(err)?;
            }
        }
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(emptiest_corner(p, b))
        .draw()
        .map_err(err)?;
    Ok(())
}

/// The corner whose quarter of the panel holds the fewest points: where the legend hides least.
fn emptiest_corner(p: &Panel, b: Bounds) -> SeriesLabelPosition {
    let (xm, ym) = (b.0 + 0.5 * (b.1 - b.0), b.2 + 0.5 * (b.3 - b.2));
    let mut count = [0usize; 4];
    for &(x, y) in p.series.iter().flat_map(|s| &s.points) {
        count[usize::from(x > xm) + 2 * usize::from(y < ym)] += 1;
    }
    let corners = [
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::LowerLeft,
        SeriesLabelPosition::LowerRight,
    ];
    let best = (0..4).min_by_key(|&i| count[i]).unwrap_or(0);
    corners[best].clone()
}

fn grid(n: usize) -> (usize, usize) {
    let cols = (n as f64).sqrt().ceil().max(1.0) as usize;
    (n.div_ceil(cols).max(1), cols)
}

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, f: &Figure) -> PlotResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&f.title, ("sans-serif", 20)).map_err(err)?;
    let (rows, cols) = grid(f.panels.len());
    let b = bounds(f);
    for (area, p) in root.split_evenly((rows, cols)).iter().zip(&f.panels) {
        draw_panel(area, f, p, b)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png`: the panels on a grid, on one scale.
pub fn figure(stem: &Path, f: &Figure) -> PlotResult {
    register_font();
    let (rows, cols) = grid(f.panels.len());
    let (w, h) = if f.panels.len() == 1 {
        (900, 600)
    } else {
        (cols as u32 * 420, rows as u32 * 340 + 30)
    };
    draw_figure(
        SVGBackend::new(&stem.with_extension("svg"), (w, h)).into_drawing_area(),
        f,
    )?;
    draw_figure(
        BitMapBackend::new(&stem.with_extension("png"), (w, h)).into_drawing_area(),
        f,
    )
}

/// One bar: its value and, when there is a spread, the half-width of its error bar.
#[derive(Clone, Copy)]
pub struct Bar {
    pub value: f64,
    pub error: Option<f64>,
}

pub struct BarChart {
    pub title: String,
    pub x_label: String,
    /// Groups from top to bottom (cases).
    pub groups: Vec<String>,
    /// Bars within a group (robots): name and one bar per group.
    pub bars: Vec<(String, Vec<Bar>)>,
}

fn draw_bars<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &BarChart) -> PlotResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let xmax = c
        .bars
        .iter()
        .flat_map(|b| b.1.iter())
        .map(|b| b.value + b.error.unwrap_or(0.0))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .max(1e-6)
        * 1.08;
    let ng = c.groups.len().max(1);
    let label_width = c.groups.iter().map(|g| g.len()).max().unwrap_or(4) as u32 * 8 + 16;
    let groups = c.groups.clone();
    let mut chart = ChartBuilder::on(&root)
        .caption(&c.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(label_width)
        .build_cartesian_2d(0f64..xmax, 0f64..ng as f64)
        .map_err(err)?;
    // Group g is drawn in the band [ng - g - 1, ng - g): the first case on top.
    let label = move |y: &f64| {
        let band = y.floor();
        if (y - band - 0.5).abs() < 0.26 && band >= 0.0 {
            groups
                .get(ng.saturating_sub(band as usize + 1))
                .cloned()
                .unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(ng * 2 + 1)
        .y_label_formatter(&label)
        .x_desc(c.x_label.as_str())
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    let nb = c.bars.len().max(1);
    let height = 0.8 / nb as f64;
    for (b, (name, values)) in c.bars.iter().enumerate() {
        let col = color(b + 1);
        let top = |g: usize| (ng - g) as f64 - 0.1 - height * b as f64;
        let rects = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.value.is_finite())
            .map(|(g, v)| {
                Rectangle::new(
                    [(0.0, top(g)), (v.value, top(g) - height * 0.9)],
                    col.filled(),
                )
            });
        chart
            .draw_series(rects)
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], col.filled()));
        let errors = values.iter().enumerate().filter_map(|(g, v)| {
            let e = v.error.filter(|e| e.is_finite() && v.value.is_finite())?;
            let y = top(g) - height * 0.45;
            Some(ErrorBar::new_horizontal(
                y,
                (v.value - e).max(0.0),
                v.value,
                v.value + e,
                BLACK.stroke_width(1),
                6,
            ))
        });
        chart.draw_series(errors).map_err(err)?;
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `stem.svg` and `stem.png`: horizontal bars, groups from top to bottom.
pub fn bar_chart(stem: &Path, c: &BarChart) -> PlotResult {
    register_font();
    let bars = c.groups.len() * c.bars.len().max(1);
    let size = (900, (120 + bars as u32 * 14).max(400));
    draw_bars(
        SVGBackend::new(&stem.with_extension("svg"), size).into_drawing_area(),
        c,
    )?;
    draw_bars(
        BitMapBackend::new(&stem.with_extension("png"), size).into_drawing_area(),
        c,
    )
}
