//! `errors.png`: ‖ξ_L(t)‖ above ‖ς_F(t)‖, with the run's events as dashed vertical lines.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::FONT;
use corral_world::events::Event;

use super::input::{ErrorSample, Role, Summary};
use super::role_colour;

/// The figure's size in pixels.
pub const SIZE: (u32, u32) = (1200, 800);
/// The event kinds marked on the plots, each with its colour.
const MARKED: [(&str, RGBColor); 8] = [
    ("kill", RGBColor(0, 0, 0)),
    ("merge", RGBColor(148, 103, 189)),
    ("detect", RGBColor(255, 127, 14)),
    ("join", RGBColor(23, 190, 207)),
    ("restart", RGBColor(140, 86, 75)),
    ("home", RGBColor(227, 119, 194)),
    ("formed", RGBColor(188, 189, 34)),
    ("reformed", RGBColor(127, 127, 127)),
];
/// Event labels cycle through this many heights so that close events stay readable.
const LABEL_ROWS: usize = 5;

/// One of the two plots.
struct ErrorPlot {
    caption: &'static str,
    y_desc: &'static str,
    colour: RGBColor,
    value: fn(&ErrorSample) -> f64,
}

/// Draws `errors.png` at `path`.
pub fn draw(path: &Path, summary: &Summary, errors: &[ErrorSample]) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "{} (seed {}): formation and containment errors",
        summary.scenario, summary.seed
    );
    let body = root.titled(&title, (FONT, 24))?;
    let plots = [
        ErrorPlot {
            caption: "‖ξ_L(t)‖: formation error of the leaders",
            y_desc: "‖ξ_L‖ (m)",
            colour: role_colour(Role::Leader),
            value: |e| e.formation,
        },
        ErrorPlot {
            caption: "‖ς_F(t)‖: containment error of the followers",
            y_desc: "‖ς_F‖ (m)",
            colour: role_colour(Role::Follower),
            value: |e| e.containment,
        },
    ];
    let events: Vec<(&Event, RGBColor)> = summary
        .events
        .iter()
        .filter_map(|e| Some((e, colour_of(&e.kind)?)))
        .collect();
    for (area, plot) in body.split_evenly((2, 1)).iter().zip(&plots) {
        draw_plot(area, plot, errors, &events)?;
    }
    root.present()?;
    Ok(())
}

/// The colour of a marked event kind; `None` for kinds not marked.
fn colour_of(kind: &str) -> Option<RGBColor> {
    MARKED.iter().find(|(k, _)| *k == kind).map(|&(_, c)| c)
}

/// What an event's line is labelled with: its kind, and its robot if it has one.
fn event_label(event: &Event) -> String {
    match event.robot {
        Some(robot) => format!("{} {robot}", event.kind),
        None => event.kind.clone(),
    }
}

/// The time axis: from the first to the last sample (one second if they coincide).
fn time_range(errors: &[ErrorSample]) -> (f64, f64) {
    let first = errors.first().map_or(0.0, |e| e.t);
    let last = errors.last().map_or(0.0, |e| e.t);
    (first, if last > first { last } else { first + 1.0 })
}

/// The top of the value axis: above the largest finite value, with room for the labels.
fn value_top(values: impl Iterator<Item = f64>) -> f64 {
    let max = values.filter(|v| v.is_finite()).fold(0.0, f64::max);
    if max > 0.0 { max * 1.3 } else { 1.0 }
}

/// Draws one plot into `area`: its curve, then the `events` within its time range.
fn draw_plot(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    plot: &ErrorPlot,
    errors: &[ErrorSample],
    events: &[(&Event, RGBColor)],
) -> Result<()> {
    let (t0, t1) = time_range(errors);
    let top = value_top(errors.iter().map(plot.value));
    let mut chart = ChartBuilder::on(area)
        .caption(plot.caption, (FONT, 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(t0..t1, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(plot.y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE)
        .draw()?;
    let points = errors
        .iter()
        .map(|e| (e.t, (plot.value)(e)))
        .filter(|(_, v)| v.is_finite());
    let colour = plot.colour;
    chart
        .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
        .label(plot.y_desc)
        .legend(move |(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], colour.stroke_width(2)));
    let mut in_legend = BTreeSet::new();
    let within = events.iter().filter(|(e, _)| (t0..=t1).contains(&e.t));
    for (i, &(event, colour)) in within.enumerate() {
        let line = [(event.t, 0.0), (event.t, top)];
        let anno = chart.draw_series(DashedLineSeries::new(line, 6, 4, colour.stroke_width(1)))?;
        if in_legend.insert(event.kind.as_str()) {
            anno.label(event.kind.as_str())
                .legend(move |(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], colour));
        }
        let height = top * (0.97 - 0.05 * (i % LABEL_ROWS) as f64);
        let text = Text::new(
            event_label(event),
            (3, 0),
            (FONT, 12).into_font().color(&colour),
        );
        chart.draw_series([EmptyElement::at((event.t, height)) + text])?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::MiddleRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(kind: &str, robot: Option<u32>) -> Event {
        Event::new(1.0, kind, robot)
    }

    #[test]
    fn marks_only_the_listed_kinds() {
        assert!(colour_of("kill").is_some() && colour_of("reformed").is_some());
        assert!(colour_of("clustered").is_none() && colour_of("contained").is_none());
        let distinct: BTreeSet<_> = MARKED.iter().map(|(_, c)| (c.0, c.1, c.2)).collect();
        assert_eq!(distinct.len(), MARKED.len());
    }

    #[test]
    fn labels_name_the_robot() {
        assert_eq!(event_label(&event("kill", Some(4))), "kill 4");
        assert_eq!(event_label(&event("formed", None)), "formed");
    }

    #[test]
    fn axes_cover_the_data() {
        let e = |t, v| ErrorSample {
            t,
            formation: v,
            containment: f64::NAN,
        };
        assert_eq!(time_range(&[e(0.0, 1.0), e(4.0, 2.0)]), (0.0, 4.0));
        assert_eq!(time_range(&[e(2.0, 1.0)]), (2.0, 3.0));
        assert!((value_top([1.0, f64::NAN, 2.0].into_iter()) - 2.6).abs() < 1e-12);
        assert_eq!(value_top([f64::NAN, 0.0].into_iter()), 1.0);
    }
}
