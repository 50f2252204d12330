//! The lab's one plotting layer, for the figures of a run and the paper's:
//! panels of lines and shaded bands on linear or logarithmic axes, laid out
//! under a title, as PNG or SVG (by the file's extension). Text is drawn
//! with DejaVu Sans compiled into the binary (no system fonts).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

pub const FONT: &str = "sans-serif";
pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
pub const GREY: RGBColor = RGBColor(110, 110, 110);
pub const JOINT: [RGBColor; 3] = [BLUE, ORANGE, GREEN];

/// Points per drawn line; longer lines keep each bucket's min and max.
const MAX_POINTS: usize = 4000;

type Res = Result<(), Box<dyn std::error::Error>>;

#[derive(Clone, Debug)]
pub struct Line {
    pub label: Option<String>,
    pub pts: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub width: u32,
    /// Dash and gap lengths \[px\]; None: solid.
    pub dash: Option<(u32, u32)>,
    /// Draw a dot at each point as well.
    pub dots: bool,
}

impl Line {
    pub fn new(
        label: impl Into<String>,
        pts: Vec<(f64, f64)>,
        color: RGBColor,
        width: u32,
    ) -> Self {
        Self {
            label: Some(label.into()),
            pts,
            color,
            width,
            dash: None,
            dots: false,
        }
    }
    pub fn unlabelled(pts: Vec<(f64, f64)>, color: RGBColor, width: u32) -> Self {
        Self {
            label: None,
            ..Self::new("", pts, color, width)
        }
    }
    pub fn dashed(self) -> Self {
        Self {
            dash: Some((8, 5)),
            ..self
        }
    }
    /// Short dashes.
    pub fn dotted(self) -> Self {
        Self {
            dash: Some((2, 5)),
            ..self
        }
    }
    pub fn dots(self) -> Self {
        Self { dots: true, ..self }
    }
}

/// Points (x, lo, hi) of a shaded band.
pub type Band = Vec<(f64, f64, f64)>;

/// One chart.
#[derive(Clone, Debug)]
pub struct Panel {
    pub caption: String,
    pub x_desc: String,
    pub y_desc: String,
    pub log_x: bool,
    pub log_y: bool,
    /// Axis ranges; None: the data's extent (padded on a linear axis).
    pub x: Option<(f64, f64)>,
    pub y: Option<(f64, f64)>,
    /// Let the y axis take in 0 (a CPS).
    pub y_zero: bool,
    /// Tick labels of a value on an axis spanning lo..hi: `(v, lo, hi)`.
    pub x_fmt: fn(f64, f64, f64) -> String,
    pub y_fmt: fn(f64, f64, f64) -> String,
    pub lines: Vec<Line>,
    /// Shaded bands (x, lo, hi); non-finite points break a band.
    pub bands: Vec<(Band, RGBColor)>,
    /// None: the corner that hides the fewest line points.
    pub legend: Option<SeriesLabelPosition>,
}

impl Panel {
    pub fn new(caption: impl Into<String>, x_desc: &str, y_desc: &str) -> Self {
        Self {
            caption: caption.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            log_x: false,
            log_y: false,
            x: None,
            y: None,
            y_zero: false,
            x_fmt: |v, _, _| tick(v),
            y_fmt: |v, _, _| tick(v),
            lines: Vec::new(),
            bands: Vec::new(),
            legend: Some(SeriesLabelPosition::UpperRight),
        }
    }
    pub fn log_x(mut self) -> Self {
        self.log_x = true;
        self
    }
    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }
    pub fn x(mut self, lo: f64, hi: f64) -> Self {
        self.x = Some((lo, hi));
        self
    }
    pub fn y(mut self, lo: f64, hi: f64) -> Self {
        self.y = Some((lo, hi));
        self
    }
    pub fn legend(mut self, pos: SeriesLabelPosition) -> Self {
        self.legend = Some(pos);
        self
    }
    pub fn line(mut self, l: Line) -> Self {
        self.lines.push(l);
        self
    }

    /// Dashed lines at ±`lim` across `span`, labelled once.
    pub fn limits(
        &mut self,
        label: impl Into<String>,
        span: (f64, f64),
        lim: f64,
        color: RGBColor,
    ) {
        let at = |y: f64| vec![(span.0, y), (span.1, y)];
        self.lines
            .push(Line::new(label, at(lim), color, 1).dashed());
        self.lines
            .push(Line::unlabelled(at(-lim), color, 1).dashed());
    }

    /// The band |y| < b(t), shaded, with its two bounds drawn, labelled once.
    pub fn bounds(&mut self, label: impl Into<String>, t: &[f64], b: &[f64], color: RGBColor) {
        self.bands
            .push((t.iter().zip(b).map(|(&t, &b)| (t, -b, b)).collect(), color));
        self.lines
            .push(Line::new(label, zip(t, b.iter().copied()), color, 1));
        self.lines
            .push(Line::unlabelled(zip(t, b.iter().map(|v| -v)), color, 1));
    }

    pub(crate) fn usable(&self, p: (f64, f64)) -> bool {
        p.0.is_finite()
            && p.1.is_finite()
            && (!self.log_x || p.0 > 0.0)
            && (!self.log_y || p.1 > 0.0)
    }

    fn extent(&self) -> ((f64, f64), (f64, f64)) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let mut take = |x: f64, y: f64| {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        };
        for l in &self.lines {
            for &p in &l.pts {
                if self.usable(p) && self.x.is_none_or(|(a, b)| p.0 >= a && p.0 <= b) {
                    take(p.0, p.1);
                }
            }
        }
        for (b, _) in &self.bands {
            for &(x, lo, hi) in b {
                if self.usable((x, lo)) && self.usable((x, hi)) {
                    take(x, lo);
                    take(x, hi);
                }
            }
        }
        if self.y_zero {
            y0 = y0.min(0.0);
            y1 = y1.max(0.0);
        }
        let x = match self.x {
            Some((a, b)) if b > a => (a, b),
            Some((a, _)) => (a, a + 1.0),
            None => pad(x0, x1, self.log_x, false),
        };
        let y = self.y.unwrap_or_else(|| pad(y0, y1, self.log_y, true));
        (x, y)
    }

    /// The corner whose legend box (`fw` × `fh` of the plot, as fractions)
    /// covers the fewest line points; ties go to upper right, upper left, ...
    fn legend_corner(
        &self,
        (x0, x1): (f64, f64),
        (y0, y1): (f64, f64),
        fw: f64,
        fh: f64,
    ) -> SeriesLabelPosition {
        let scale = |v: f64, lo: f64, hi: f64, log: bool| {
            if log {
                (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
            } else {
                (v - lo) / (hi - lo)
            }
        };
        let mut counts = [0usize; 4]; // UR, UL, LR, LL
        let mut count = |x: f64, y: f64| {
            let (u, v) = (scale(x, x0, x1, self.log_x), scale(y, y0, y1, self.log_y));
            if !(u.is_finite() && v.is_finite()) {
                return;
            }
            let (right, left, top, bottom) = (u > 1.0 - fw, u < fw, v > 1.0 - fh, v < fh);
            counts[0] += usize::from(right && top);
            counts[1] += usize::from(left && top);
            counts[2] += usize::from(right && bottom);
            counts[3] += usize::from(left && bottom);
        };
        for l in &self.lines {
            let step = (l.pts.len() / 3000).max(1);
            for w in l.pts.windows(2).step_by(step) {
                // Short lines (limits, markers) are sampled along their segments.
                let sub = if l.pts.len() < 50 { 40 } else { 1 };
                for j in 0..sub {
                    let a = j as f64 / sub as f64;
                    count(
                        w[0].0 + a * (w[1].0 - w[0].0),
                        w[0].1 + a * (w[1].1 - w[0].1),
                    );
                }
            }
        }
        let best = (0..4).min_by_key(|&c| counts[c]).unwrap_or(0);
        [
            SeriesLabelPosition::UpperRight,
            SeriesLabelPosition::UpperLeft,
            SeriesLabelPosition::LowerRight,
            SeriesLabelPosition::LowerLeft,
        ][best]
            .clone()
    }
}

/// The points (t_k, y_k) of a sampled signal.
pub fn zip(t: &[f64], y: impl IntoIterator<Item = f64>) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y).collect()
}

/// A usable axis range from a data extent.
fn pad(lo: f64, hi: f64, log: bool, margin: bool) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return if log { (0.1, 10.0) } else { (-1.0, 1.0) };
    }
    if log {
        let (lo, hi) = if hi <= lo {
            (lo / 2.0, lo * 2.0)
        } else {
            (lo, hi)
        };
        return if margin {
            (lo / 1.3, hi * 1.3)
        } else {
            (lo, hi)
        };
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return (lo - d, hi + d);
    }
    let p = if margin { 0.05 * (hi - lo) } else { 0.0 };
    if !p.is_finite() {
        return (lo, hi);
    }
    (lo - p, hi + p)
}

/// A padded linear axis range from a data extent.
pub fn pad_range(lo: f64, hi: f64) -> (f64, f64) {
    pad(lo, hi, false, true)
}

/// Tick label: plain for moderate magnitudes, else scientific.
pub fn tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if !(1e-2..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{e}", trim(m.to_string()));
    }
    trim(format!("{v:.3}"))
}

/// Tick label for an axis spanning `lo..hi`: scientific notation for tiny or
/// huge values, else as many decimals as the span needs.
pub fn span_tick(v: f64, lo: f64, hi: f64) -> String {
    let mag = lo.abs().max(hi.abs());
    if v == 0.0 || v.abs() < 1e-12 * mag {
        return "0".into();
    }
    let trim = |s: &str| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if !(1e-2..1e5).contains(&mag) {
        let s = format!("{v:.2e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{e}", trim(m));
    }
    let decimals = (2.0 - (hi - lo).log10().floor()).clamp(0.0, 8.0) as usize;
    trim(&format!("{v:.decimals$}"))
}

/// Tick label as Rust prints `v`, shortened to 3 decimals past 7 characters.
pub fn plain_tick(v: f64) -> String {
    let s = format!("{v}");
    if s.len() > 7 {
        format!("{v:.3}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    } else {
        s
    }
}

/// At most about `max` points: each bucket keeps its min and max, in order.
fn decimate(run: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if run.len() <= max {
        return run.to_vec();
    }
    let bucket = run.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in run.chunks(bucket) {
        let (mut imin, mut imax) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[imin].1 {
                imin = i;
            }
            if p.1 > chunk[imax].1 {
                imax = i;
            }
        }
        out.push(chunk[imin.min(imax)]);
        if imin != imax {
            out.push(chunk[imin.max(imax)]);
        }
    }
    out
}

pub fn register_fonts() -> Result<(), String> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let bad = |_| "the built-in DejaVu Sans font does not load".to_string();
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .map_err(bad)?;
        plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).map_err(bad)
    })
    .clone()
}

macro_rules! contents {
    ($chart:ident, $p:ident, $legend:expr, $x:expr, $y:expr) => {{
        let (xr, yr) = ($x, $y);
        let clip = |p: &(f64, f64)| {
            (
                p.0,
                p.1.clamp(
                    yr.0 - 10.0 * (yr.1 - yr.0).abs(),
                    yr.1 + 10.0 * (yr.1 - yr.0).abs(),
                ),
            )
        };
        for (band, color) in &$p.bands {
            for run in band
                .split(|b| !($p.usable((b.0, b.1)) && $p.usable((b.0, b.2))))
                .filter(|r| r.len() >= 2)
            {
                let step = run.len().div_ceil(MAX_POINTS).max(1);
                let upper = run.iter().step_by(step).map(|b| (b.0, b.2));
                let lower = run.iter().rev().step_by(step).map(|b| (b.0, b.1));
                let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
                $chart.draw_series(std::iter::once(Polygon::new(
                    poly,
                    color.mix(0.10).filled(),
                )))?;
            }
        }
        let mut labelled = false;
        for line in &$p.lines {
            let style = ShapeStyle::from(&line.color).stroke_width(line.width);
            let in_x = |p: &(f64, f64)| p.0 >= xr.0 && p.0 <= xr.1;
            let mut runs: Vec<Vec<(f64, f64)>> = line
                .pts
                .split(|p| !$p.usable(*p))
                .filter(|r| !r.is_empty())
                .map(|r| r.iter().filter(|p| in_x(p)).map(clip).collect::<Vec<_>>())
                .filter(|r| !r.is_empty())
                .collect();
            if runs.is_empty() {
                runs.push(Vec::new());
            }
            for (n, run) in runs.into_iter().enumerate() {
                let pts = decimate(&run, MAX_POINTS);
                if line.dots {
                    $chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 2, line.color.filled())))?;
                }
                let anno = match line.dash {
                    Some((size, gap)) => {
                        $chart.draw_series(DashedLineSeries::new(pts, size, gap, style))?
                    }
                    None => $chart.draw_series(LineSeries::new(pts, style))?,
                };
                if let (0, Some(label)) = (n, &line.label) {
                    anno.label(label.as_str())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], style));
                    labelled = true;
                }
            }
        }
        if labelled {
            $chart
                .configure_series_labels()
                .position($legend)
                .label_font((FONT, 13))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.5))
                .draw()?;
        }
    }};
}

macro_rules! mesh {
    ($chart:ident, $p:ident, $x:expr, $y:expr) => {{
        let ((x0, x1), (y0, y1)) = ($x, $y);
        let x_fmt = |v: &f64| ($p.x_fmt)(*v, x0, x1);
        let y_fmt = |v: &f64| ($p.y_fmt)(*v, y0, y1);
        $chart
            .configure_mesh()
            .x_desc($p.x_desc.as_str())
            .y_desc($p.y_desc.as_str())
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 14))
            .light_line_style(BLACK.mix(0.05))
            .draw()?;
    }};
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Res
where
    DB::ErrorType: 'static,
{
    let ((x0, x1), (y0, y1)) = p.extent();
    let legend = p.legend.clone().unwrap_or_else(|| {
        // Legend box in pixels: 13 px text, about 7.3 px a character.
        let labels: Vec<&String> = p.lines.iter().filter_map(|l| l.label.as_ref()).collect();
        let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as f64;
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = ((w as f64 - 110.0).max(50.0), (h as f64 - 100.0).max(50.0));
        let fw = ((chars * 7.3 + 50.0) / pw).min(0.95);
        let fh = ((labels.len() as f64 * 19.0 + 16.0) / ph).min(0.95);
        p.legend_corner((x0, x1), (y0, y1), fw, fh)
    });
    let mut b = ChartBuilder::on(area);
    b.caption(&p.caption, (FONT, 16))
        .margin(10)
        .margin_right(20)
        .x_label_area_size(42)
        .y_label_area_size(80);
    match (p.log_x, p.log_y) {
        (false, false) => {
            let mut c = b.build_cartesian_2d(x0..x1, y0..y1)?;
            mesh!(c, p, (x0, x1), (y0, y1));
            contents!(c, p, legend.clone(), (x0, x1), (y0, y1));
        }
        (true, false) => {
            let mut c = b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?;
            mesh!(c, p, (x0, x1), (y0, y1));
            contents!(c, p, legend.clone(), (x0, x1), (y0, y1));
        }
        (false, true) => {
            let mut c = b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
            mesh!(c, p, (x0, x1), (y0, y1));
            contents!(c, p, legend.clone(), (x0, x1), (y0 / 1e6, y1 * 1e6));
        }
        (true, true) => {
            let mut c = b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
            mesh!(c, p, (x0, x1), (y0, y1));
            contents!(c, p, legend.clone(), (x0, x1), (y0 / 1e6, y1 * 1e6));
        }
    }
    Ok(())
}

/// How a figure's panels share the area under its title.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Layout {
    /// `rows` × `cols`, filled row by row.
    Grid(usize, usize),
    /// Two panels, one above the other; the upper takes this share of the height.
    Stacked(f64),
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    layout: Layout,
    panels: &[Panel],
) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let area = root.titled(title, (FONT, 20))?;
    let areas = match layout {
        Layout::Grid(rows, cols) => area.split_evenly((rows.max(1), cols.max(1))),
        Layout::Stacked(share) => {
            let (_, h) = area.dim_in_pixel();
            let (upper, lower) = area.split_vertically((h as f64 * share) as i32);
            vec![upper, lower]
        }
    };
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p)?;
    }
    root.present()?;
    Ok(())
}

/// Draw `panels` in `layout` under `title` into `path`: SVG if it ends in
/// `.svg`, else PNG.
pub fn figure(
    path: &Path,
    size: (u32, u32),
    title: &str,
    layout: Layout,
    panels: &[Panel],
) -> Result<(), String> {
    register_fonts()?;
    let fail = |e: Box<dyn std::error::Error>| format!("cannot draw {}: {e}", path.display());
    if path.extension().is_some_and(|e| e == "svg") {
        let root = SVGBackend::new(path, size).into_drawing_area();
        draw_figure(&root, title, layout, panels).map_err(fail)
    } else {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        draw_figure(&root, title, layout, panels).map_err(fail)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks() {
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(1e-3), "1e-3");
        assert_eq!(tick(414.2136), "414.214");
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(1e5), "1e5");
    }

    #[test]
    fn ranges() {
        assert_eq!(
            pad(f64::INFINITY, f64::NEG_INFINITY, false, true),
            (-1.0, 1.0)
        );
        assert_eq!(pad(1.0, 1.0, true, false), (0.5, 2.0));
        let p = Panel::new("c", "x", "y").log_x().log_y().line(Line::new(
            "a",
            vec![(0.0, 1.0), (1.0, -1.0), (10.0, 100.0)],
            BLUE,
            1,
        ));
        let ((x0, x1), (y0, y1)) = p.extent();
        assert_eq!((x0, x1), (10.0 / 2.0, 20.0));
        assert!(y0 < 100.0 && y1 > 100.0);
    }

    #[test]
    fn draws_every_kind_of_axis_and_empty_panels() {
        let dir = std::env::temp_dir().join(format!("rrr-paper-draw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pts: Vec<(f64, f64)> = (1..100).map(|i| (i as f64, (i * i) as f64)).collect();
        let panels = vec![
            Panel::new("lin", "x [s]", "y [rad]").line(Line::new("a", pts.clone(), BLUE, 2)),
            Panel::new("logx", "x", "y")
                .log_x()
                .line(Line::new("b", pts.clone(), RED, 1).dashed()),
            Panel::new("logy", "x", "y")
                .log_y()
                .line(Line::new("c", pts.clone(), GREEN, 1).dots()),
            Panel::new("loglog", "x", "y")
                .log_x()
                .log_y()
                .line(Line::new("d", vec![(f64::NAN, 1.0)], GREY, 1)),
        ];
        let png = dir.join("t.png");
        figure(&png, (600, 400), "test", Layout::Grid(2, 2), &panels).unwrap();
        let svg = dir.join("t.svg");
        figure(&svg, (600, 400), "test", Layout::Stacked(0.6), &panels).unwrap();
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
        assert!(std::fs::metadata(&png).unwrap().len() > 1000);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn decimation_keeps_the_extremes() {
        let run: Vec<(f64, f64)> = (0..100_000)
            .map(|i| (i as f64, ((i * 7919) % 1000) as f64))
            .collect();
        let d = decimate(&run, 1000);
        assert!(d.len() <= 1002);
        assert_eq!(d.iter().map(|p| p.1).fold(f64::MIN, f64::max), 999.0);
        assert_eq!(d.iter().map(|p| p.1).fold(f64::MAX, f64::min), 0.0);
        assert!(d.windows(2).all(|w| w[1].0 > w[0].0));
    }

    #[test]
    fn ticks_and_ranges() {
        assert_eq!(span_tick(5e-4, -1e-3, 1e-3), "5e-4");
        assert_eq!(span_tick(-4.5e-4, -1e-3, 1e-3), "-4.5e-4");
        assert_eq!(span_tick(6.0, -0.5, 6.5), "6");
        assert_eq!(span_tick(0.0025, 0.0, 0.021), "0.0025");
        assert_eq!(span_tick(2.5, 0.0, 6.3), "2.5");
        assert_eq!(span_tick(40.0, -60.0, 60.0), "40");
        assert_eq!(pad_range(f64::INFINITY, f64::NEG_INFINITY), (-1.0, 1.0));
        assert_eq!(pad_range(0.0, 0.0), (-1.0, 1.0));
        let p = Panel::new("c", "x", "y").log_x();
        assert!(!p.usable((0.0, 1.0)) && !p.usable((1.0, f64::NAN)) && p.usable((2.0, 1.0)));
        assert_eq!(plain_tick(0.25), "0.25");
        assert_eq!(plain_tick(1.0 / 3.0), "0.333");
    }

    #[test]
    fn text_is_drawn_with_the_built_in_font() {
        register_fonts().unwrap();
        let (w, h) = (300u32, 60u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.draw_text("Fig. 5 [rad]", &(FONT, 20).into_text_style(&root), (10, 10))
                .unwrap();
            root.present().unwrap();
        }
        let dark = buf.chunks(3).filter(|p| p.iter().all(|&c| c < 100)).count();
        assert!(
            dark > 100,
            "only {dark} dark pixels: the text was not drawn"
        );
    }
}
