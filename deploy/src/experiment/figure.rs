//! `experiment.png`, in the paper's form: for a curve metric one panel per variant with the
//! median over the trials as a line and their range as a band (Fig. 8); for a scalar metric a
//! box plot per variant — median, quartiles, range — (Fig. 10).

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use super::results::{Spread, TrialResult, band};
use crate::figures::{FONT, register_bundled_font};

/// The figure's size in pixels.
pub const SIZE: (u32, u32) = (1400, 900);
const BLUE: RGBColor = RGBColor(31, 119, 180);

/// What the figure is of.
pub struct FigureSpec<'a> {
    /// The experiment's name and what it measures.
    pub title: String,
    /// The axes' names, joined.
    pub axis: String,
    /// The metric.
    pub metric: &'a str,
    /// Whether the metric is a curve over time.
    pub curve: bool,
    /// Each variant's labels, in order.
    pub variants: &'a [Vec<String>],
}

/// How a metric is written on an axis, with its unit.
fn metric_label(metric: &str) -> String {
    let unit = match metric {
        "settling_time_s" | "wall_s" => "s",
        "grape_rounds" => "ticks",
        "followers_inside_hull" | "collisions" => "count",
        "leader_saturated_share" => "share",
        "leader_reversals_per_s" => "1/s",
        _ => "m",
    };
    format!(
        "{} ({unit})",
        metric
            .trim_end_matches("_per_s")
            .trim_end_matches("_s")
            .replace('_', " ")
    )
}

/// Draws the figure of `results` at `path`.
pub fn draw(path: &Path, spec: &FigureSpec<'_>, results: &[TrialResult]) -> Result<()> {
    register_bundled_font()?;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let body = root.titled(&spec.title, (FONT, 22))?;
    if spec.curve {
        draw_bands(&body, spec, results)?;
    } else {
        draw_boxes(&body, spec, results)?;
    }
    root.present()?;
    Ok(())
}

/// Rows and columns for the panels of `variants`: one row per value of the first axis and one
/// column per value of the second when there are two axes (the first varies slowest), else as
/// near a square as fits, wider than tall.
fn grid(variants: &[Vec<String>]) -> (usize, usize) {
    let n = variants.len().max(1);
    let distinct = |axis: usize| {
        let mut seen: Vec<&String> = Vec::new();
        for label in variants.iter().filter_map(|l| l.get(axis)) {
            if !seen.contains(&label) {
                seen.push(label);
            }
        }
        seen.len()
    };
    let (first, second) = (distinct(0), distinct(1));
    if second > 0 && first * second == n {
        return (first, second);
    }
    let rows = ((n as f64).sqrt().floor() as usize).max(1);
    (rows, n.div_ceil(rows))
}

fn ok_of(results: &[TrialResult], v: usize) -> Vec<&TrialResult> {
    results
        .iter()
        .filter(|r| r.variant == v && r.ok())
        .collect()
}

fn draw_bands(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    spec: &FigureSpec<'_>,
    results: &[TrialResult],
) -> Result<()> {
    let bands: Vec<_> = (0..spec.variants.len())
        .map(|v| band(&ok_of(results, v), spec.metric))
        .collect();
    let t_end = bands.iter().flatten().map(|b| b.0).fold(1.0, f64::max);
    let top = bands
        .iter()
        .flatten()
        .map(|b| b.3)
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.05;
    for ((panel, b), labels) in area
        .split_evenly(grid(spec.variants))
        .iter()
        .zip(&bands)
        .zip(spec.variants)
    {
        let trials = ok_of(results, labels_index(spec, labels)).len();
        let caption = format!("{} = {} ({trials})", spec.axis, labels.join(" / "));
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, (FONT, 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, 0.0..top)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(metric_label(spec.metric))
            .x_labels(6)
            .y_labels(6)
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .light_line_style(WHITE)
            .draw()?;
        // The band: the maxima forward, the minima back.
        let outline: Vec<(f64, f64)> = (b.iter().map(|p| (p.0, p.3)))
            .chain(b.iter().rev().map(|p| (p.0, p.1)))
            .collect();
        if !outline.is_empty() {
            chart.draw_series([Polygon::new(outline, BLUE.mix(0.25).filled())])?;
        }
        chart.draw_series(LineSeries::new(
            b.iter().map(|p| (p.0, p.2)),
            BLUE.stroke_width(2),
        ))?;
    }
    Ok(())
}

/// The index of the variant with `labels`.
fn labels_index(spec: &FigureSpec<'_>, labels: &[String]) -> usize {
    spec.variants.iter().position(|l| l == labels).unwrap_or(0)
}

fn draw_boxes(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    spec: &FigureSpec<'_>,
    results: &[TrialResult],
) -> Result<()> {
    let spreads: Vec<Option<Spread>> = (0..spec.variants.len())
        .map(|v| {
            let values = ok_of(results, v)
                .into_iter()
                .filter_map(|r| r.metrics.get(spec.metric).copied().flatten());
            Spread::of(values)
        })
        .collect();
    let top = spreads
        .iter()
        .flatten()
        .map(|s| s.max)
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.1;
    let n = spec.variants.len();
    let labels: Vec<String> = spec.variants.iter().map(|l| l.join(" / ")).collect();
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc(spec.axis.clone())
        .y_desc(metric_label(spec.metric))
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE)
        .draw()?;
    for (i, s) in spreads.iter().enumerate() {
        let x = i as f64;
        let Some(s) = s else {
            let text = Text::new("no value", (x - 0.15, top * 0.05), (FONT, 13));
            chart.draw_series([text])?;
            continue;
        };
        let w = 0.25;
        chart.draw_series([Rectangle::new(
            [(x - w, s.q1), (x + w, s.q3)],
            BLUE.mix(0.3).filled(),
        )])?;
        chart.draw_series([Rectangle::new([(x - w, s.q1), (x + w, s.q3)], BLUE)])?;
        chart.draw_series([PathElement::new(
            [(x - w, s.median), (x + w, s.median)],
            BLUE.stroke_width(3),
        )])?;
        for (from, to) in [(s.q3, s.max), (s.q1, s.min)] {
            chart.draw_series([PathElement::new([(x, from), (x, to)], BLACK)])?;
            chart.draw_series([PathElement::new(
                [(x - w / 2.0, to), (x + w / 2.0, to)],
                BLACK,
            )])?;
        }
        let text = Text::new(
            format!("n = {}", s.count),
            (x - 0.12, top * 0.98),
            (FONT, 12),
        );
        chart.draw_series([text])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_axes_give_a_row_per_first_value_and_a_column_per_second() {
        let labels = |pairs: &[(&str, &str)]| -> Vec<Vec<String>> {
            (pairs.iter())
                .map(|(a, b)| vec![a.to_string(), b.to_string()])
                .collect()
        };
        let sweep = labels(&[
            ("0", "a"),
            ("0", "b"),
            ("0", "c"),
            ("1", "a"),
            ("1", "b"),
            ("1", "c"),
        ]);
        assert_eq!(grid(&sweep), (2, 3));
        let one_axis =
            |n: usize| -> Vec<Vec<String>> { (0..n).map(|i| vec![i.to_string()]).collect() };
        assert_eq!(grid(&one_axis(4)), (2, 2));
        assert_eq!(grid(&one_axis(5)), (2, 3));
        assert_eq!(grid(&[]), (1, 1));
    }

    #[test]
    fn metrics_are_labelled_with_their_units() {
        assert_eq!(metric_label("settling_time_s"), "settling time (s)");
        assert_eq!(metric_label("formation_error"), "formation error (m)");
        assert_eq!(metric_label("grape_rounds"), "grape rounds (ticks)");
        assert_eq!(
            metric_label("leader_reversals_per_s"),
            "leader reversals (1/s)"
        );
    }
}
