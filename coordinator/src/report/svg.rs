//! SVG drawings with plotters' SVG backend (text is written as `<text>` elements, so no
//! system font is needed): curves with bootstrap bands and critical-difference diagrams.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::ReportError;
use super::curves::CurveSet;
use super::pairwise::EnvDiagram;

/// Width of every drawing, in pixels.
const WIDTH: u32 = 900;
/// Height of a curves drawing.
const CURVES_HEIGHT: u32 = 540;

fn plot_error(what: &str, e: impl std::fmt::Display) -> ReportError {
    ReportError::Plot {
        what: what.to_owned(),
        reason: e.to_string(),
    }
}

/// A range padded so that it is never empty.
pub(crate) fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// The colour of series `i`.
pub(crate) fn colour(i: usize) -> PaletteColor<Palette99> {
    Palette99::pick(i)
}

/// `curves_<env>_<metric>.svg`: one coloured mean line and translucent band per
/// descriptor, a legend, and labelled axes.
///
/// # Errors
/// [`ReportError::Plot`] if plotters fails.
pub fn curves_svg(set: &CurveSet) -> Result<String, ReportError> {
    let what = format!("curves of {} in {}", set.metric, set.env);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, CURVES_HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_error(&what, e))?;
        let x_max = set
            .series
            .iter()
            .filter_map(|s| s.generations.last())
            .max()
            .copied()
            .unwrap_or(0) as f64;
        let (y_lo, y_hi) = set
            .series
            .iter()
            .flat_map(|s| s.band.lower.iter().chain(&s.band.upper).chain(&s.band.mean))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let (y_lo, y_hi) = padded(y_lo, y_hi);
        let (x_lo, x_hi) = if x_max > 0.0 {
            (0.0, x_max)
        } else {
            (-0.5, 0.5)
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{}: {}", set.env, set.metric), ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)
            .map_err(|e| plot_error(&what, e))?;
        chart
            .configure_mesh()
            .x_labels((x_max as usize + 1).clamp(2, 11))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .x_desc("generation")
            .y_desc(set.metric.name())
            .draw()
            .map_err(|e| plot_error(&what, e))?;
        for (i, s) in set.series.iter().enumerate() {
            let c = colour(i);
            let xs: Vec<f64> = s.generations.iter().map(|&g| g as f64).collect();
            let band: Vec<(f64, f64)> = xs
                .iter()
                .zip(&s.band.upper)
                .map(|(&x, &y)| (x, y))
                .chain(xs.iter().zip(&s.band.lower).rev().map(|(&x, &y)| (x, y)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
                .map_err(|e| plot_error(&what, e))?;
            chart
                .draw_series(LineSeries::new(
                    xs.iter().zip(&s.band.mean).map(|(&x, &y)| (x, y)),
                    c.stroke_width(2),
                ))
                .map_err(|e| plot_error(&what, e))?
                .label(format!("{} ({} seeds)", s.label, s.seeds))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_error(&what, e))?;
        root.present().map_err(|e| plot_error(&what, e))?;
    }
    Ok(out)
}

/// `cd_<env>.svg`: the descriptors on a horizontal axis at their mean metric value
/// (best on the right), each labelled, with a bar over each group of descriptors that
/// are not significantly different (p ≥ 0.05).
///
/// # Errors
/// [`ReportError::Plot`] if plotters fails.
pub fn cd_svg(env: &EnvDiagram, metric: &str) -> Result<String, ReportError> {
    let what = format!("critical-difference diagram of {}", env.env);
    let cd = &env.diagram;
    let k = cd.order.len();
    let bars = cd.cliques.len();
    let (left, right) = (60_i32, WIDTH as i32 - 260);
    let title_h = 40_i32;
    let bar_gap = 10_i32;
    let axis_y = title_h + 20 + bar_gap * bars as i32;
    let row_h = 22_i32;
    let height = (axis_y + 40 + row_h * k as i32 + 10).max(160);
    let (lo, hi) = cd
        .means
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let (lo, hi) = padded(lo, hi);
    let x_of = |v: f64| left + ((v - lo) / (hi - lo) * f64::from(right - left)).round() as i32;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, height as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_error(&what, e))?;
        let draw_err = |e| plot_error(&what, e);
        let font = ("sans-serif", 14).into_font();
        let title = format!("{}: mean {metric} at the reported generation", env.env);
        root.draw(&Text::new(
            title,
            (left, 12),
            ("sans-serif", 18).into_font(),
        ))
        .map_err(draw_err)?;
        // The axis with five ticks.
        root.draw(&PathElement::new(
            vec![(left, axis_y), (right, axis_y)],
            BLACK,
        ))
        .map_err(draw_err)?;
        for t in 0..=4 {
            let v = lo + (hi - lo) * f64::from(t) / 4.0;
            let x = x_of(v);
            root.draw(&PathElement::new(vec![(x, axis_y - 5), (x, axis_y)], BLACK))
                .map_err(draw_err)?;
            let style = font.color(&BLACK).pos(Pos::new(HPos::Center, VPos::Top));
            root.draw(&Text::new(format!("{v:.3}"), (x, axis_y + 6), style))
                .map_err(draw_err)?;
        }
        // Descriptors: a dot on the axis and a leader down to the label, best first.
        for (row, &g) in cd.order.iter().enumerate() {
            let x = x_of(cd.means[g]);
            let y = axis_y + 40 + row_h * row as i32;
            let c = colour(row);
            root.draw(&Circle::new((x, axis_y), 4, c.filled()))
                .map_err(draw_err)?;
            root.draw(&PathElement::new(
                vec![(x, axis_y), (x, y), (right + 10, y)],
                c,
            ))
            .map_err(draw_err)?;
            let label = format!("{} ({:.4})", cd.labels[g], cd.means[g]);
            let style = font.color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
            root.draw(&Text::new(label, (right + 14, y), style))
                .map_err(draw_err)?;
        }
        // Bars over the cliques, stacked above the axis.
        for (b, clique) in cd.cliques.iter().enumerate() {
            let xs: Vec<i32> = clique.iter().map(|&g| x_of(cd.means[g])).collect();
            let (x0, x1) = (
                xs.iter().copied().min().unwrap_or(left),
                xs.iter().copied().max().unwrap_or(left),
            );
            let y = axis_y - 12 - bar_gap * b as i32;
            root.draw(&PathElement::new(
                vec![(x0 - 3, y), (x1 + 3, y)],
                BLACK.stroke_width(3),
            ))
            .map_err(draw_err)?;
        }
        root.present().map_err(draw_err)?;
    }
    Ok(out)
}
