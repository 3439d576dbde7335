//! The SVG pictures of `elites analyze` (plotters' SVG backend, text as `<text>`):
//! scatter plots coloured by label, heat maps with a colour scale, line plots, and a
//! distribution with marked values.

use crate::report::svg::{colour, padded};
use anyhow::anyhow;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

const WIDTH: u32 = 900;
const HEIGHT: u32 = 640;

fn failed(what: &str) -> impl Fn(&dyn std::fmt::Display) -> anyhow::Error + '_ {
    move |e| anyhow!("cannot draw {what}: {e}")
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    padded(lo, hi)
}

/// The chart type of the scatter, line and distribution plots.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A titled chart over `x × y` with a labelled mesh.
fn cartesian<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    (x, y): ((f64, f64), (f64, f64)),
    (x_desc, y_desc): (&str, &str),
) -> anyhow::Result<Chart<'a, 'b>> {
    let err = failed(title);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(chart)
}

/// Draws the legend of `chart`'s labelled series at `position`.
fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    position: SeriesLabelPosition,
    title: &str,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| failed(title)(&e))
}

/// A scatter plot of `points`, point `i` coloured by `labels[groups[i]]`, with a legend.
pub fn scatter(
    title: &str,
    points: &[[f64; 2]],
    groups: &[usize],
    labels: &[String],
    axes: (&str, &str),
) -> anyhow::Result<String> {
    let err = failed(title);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (x_lo, x_hi) = range(points.iter().map(|p| p[0]));
        let (y_lo, y_hi) = range(points.iter().map(|p| p[1]));
        let mut chart = cartesian(&root, title, ((x_lo, x_hi), (y_lo, y_hi)), axes)?;
        for (g, label) in labels.iter().enumerate() {
            let c = colour(g);
            let mine = points
                .iter()
                .zip(groups)
                .filter(|&(_, &k)| k == g)
                .map(|(p, _)| Circle::new((p[0], p[1]), 5, c.filled()));
            chart
                .draw_series(mine)
                .map_err(|e| err(&e))?
                .label(label.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
        }
        if !labels.is_empty() {
            legend(&mut chart, SeriesLabelPosition::UpperRight, title)?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    Ok(out)
}

/// The label of the cell under axis position `at` of an axis of `len` cells: its value in
/// `ticks` (its index where `ticks` is short), at most four decimals; empty past the end.
fn tick(ticks: &[f64], len: usize, at: f64) -> String {
    let k = at.floor() as usize;
    if k >= len {
        return String::new();
    }
    let value = ticks.get(k).copied().unwrap_or(k as f64);
    format!("{value:.4}")
        .trim_end_matches('0')
        .trim_end_matches('.')
        .to_owned()
}

/// Viridis at `t` in `[0, 1]`: linear between nine of its colours, dark blue to yellow
/// (perceptually ordered, readable in grey and by most colour-blind readers).
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let x = t * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * f).round() as u8;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A heat map of the row-major `rows × cols` `values`: cell `(i, j)` at column `j`
/// (x axis, `x_ticks`) and row `i` (y axis, `y_ticks`, the first row at the bottom),
/// coloured from dark (lowest) to light (highest), with a colour scale.
pub fn heat_map(
    title: &str,
    values: &[f64],
    (rows, cols): (usize, usize),
    (x_ticks, y_ticks): (&[f64], &[f64]),
    (x_desc, y_desc, scale_desc): (&str, &str, &str),
) -> anyhow::Result<String> {
    let err = failed(title);
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let span = if hi > lo { hi - lo } else { 1.0 };
    let shade = |v: f64| ramp(((v - lo) / span).clamp(0.0, 1.0));
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (plot, bar) = root.split_horizontally(WIDTH - 140);
        let mut chart = ChartBuilder::on(&plot)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..cols as f64, 0.0..rows as f64)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(cols.min(10) + 1)
            .y_labels(rows.min(10) + 1)
            .x_label_formatter(&|x| tick(x_ticks, cols, *x))
            .y_label_formatter(&|y| tick(y_ticks, rows, *y))
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()
            .map_err(|e| err(&e))?;
        chart
            .draw_series((0..rows).flat_map(|i| {
                (0..cols).map(move |j| {
                    let v = values[i * cols + j];
                    Rectangle::new(
                        [(j as f64, i as f64), (j as f64 + 1.0, i as f64 + 1.0)],
                        shade(v).filled(),
                    )
                })
            }))
            .map_err(|e| err(&e))?;
        let mut scale = ChartBuilder::on(&bar)
            .margin_top(50)
            .margin_bottom(57)
            .margin_right(12)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..1.0, lo..lo + span)
            .map_err(|e| err(&e))?;
        scale
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_labels(6)
            .y_label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .y_label_formatter(&|v| {
                if span >= 100.0 {
                    format!("{v:.0}")
                } else if span >= 1.0 {
                    format!("{v:.2}")
                } else {
                    format!("{v:.4}")
                }
            })
            .y_desc(scale_desc)
            .draw()
            .map_err(|e| err(&e))?;
        let steps = 100;
        scale
            .draw_series((0..steps).map(|k| {
                let a = lo + span * k as f64 / steps as f64;
                let b = lo + span * (k + 1) as f64 / steps as f64;
                Rectangle::new([(0.0, a), (1.0, b)], shade(a).filled())
            }))
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(out)
}

/// Line plots of several series over a common x axis, with a legend.
pub fn lines(
    title: &str,
    x: &[f64],
    series: &[(String, Vec<f64>)],
    axes: (&str, &str),
) -> anyhow::Result<String> {
    let err = failed(title);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (x_lo, x_hi) = range(x.iter().copied());
        let (y_lo, y_hi) = range(series.iter().flat_map(|(_, ys)| ys.iter().copied()));
        let mut chart = cartesian(&root, title, ((x_lo, x_hi), (y_lo, y_hi)), axes)?;
        for (i, (label, ys)) in series.iter().enumerate() {
            let c = colour(i);
            let points: Vec<(f64, f64)> = x
                .iter()
                .zip(ys)
                .filter(|(_, y)| y.is_finite())
                .map(|(&x, &y)| (x, y))
                .collect();
            chart
                .draw_series(LineSeries::new(points, c.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, title)?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(out)
}

/// A histogram of `values` (e.g. the joint robustness of random subsets) with a vertical
/// line and a legend entry for each of `marks`.
pub fn distribution_with_marks(
    title: &str,
    values: &[f64],
    marks: &[(String, f64)],
    x_desc: &str,
) -> anyhow::Result<String> {
    let err = failed(title);
    let (lo, hi) = range(values.iter().chain(marks.iter().map(|(_, v)| v)).copied());
    let bins = 40usize;
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for &v in values {
        let b = (((v - lo) / width) as usize).min(bins - 1);
        counts[b] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64 * 1.1;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut chart = cartesian(&root, title, ((lo, hi), (0.0, top)), (x_desc, "count"))?;
        let base = RGBColor(70, 110, 200);
        chart
            .draw_series(counts.iter().enumerate().map(|(b, &c)| {
                let x0 = lo + width * b as f64;
                Rectangle::new([(x0, 0.0), (x0 + width, c as f64)], base.mix(0.5).filled())
            }))
            .map_err(|e| err(&e))?
            .label(format!("{} random subsets", values.len()))
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], base.mix(0.5).filled())
            });
        for (i, (label, v)) in marks.iter().enumerate() {
            let c = colour(i + 1);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(*v, 0.0), (*v, top)],
                    c.stroke_width(2),
                )))
                .map_err(|e| err(&e))?
                .label(format!("{label}: {v:.0}"))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft, title)?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(out)
}
