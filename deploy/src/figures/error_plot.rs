//! `errors.png`: the team's errors and effort over time, one panel each — the leaders' slot
//! error and ‖ξ_L(t)‖ (eq. 15), the followers' ‖ς_F(t)‖ (eq. 23; left out when no follower was
//! ever active) and the control effort — with the run's events as dashed vertical lines. Values
//! that do not exist at a tick (no agreed partition yet) leave a gap; on a logarithmic axis,
//! values below its floor are drawn on the floor. Nothing is drawn outside its panel.

use std::collections::BTreeSet;
use std::ops::Range;
use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::FONT;
use corral_world::events::Event;

use super::input::{ErrorSample, Role, Summary};
use super::role_colour;

/// The figure's size in pixels.
pub const SIZE: (u32, u32) = (1200, 1000);
/// The event kinds marked on the plots, each with its colour.
const MARKED: [(&str, RGBColor); 10] = [
    ("clustered", RGBColor(31, 119, 180)),
    ("switch", RGBColor(23, 190, 207)),
    ("kill", RGBColor(0, 0, 0)),
    ("merge", RGBColor(148, 103, 189)),
    ("detect", RGBColor(255, 127, 14)),
    ("join", RGBColor(44, 160, 44)),
    ("restart", RGBColor(140, 86, 75)),
    ("home", RGBColor(227, 119, 194)),
    ("formed", RGBColor(188, 189, 34)),
    ("reformed", RGBColor(127, 127, 127)),
];
/// Event labels cycle through this many heights so that close events stay readable.
const LABEL_ROWS: usize = 5;
/// The bottom of a logarithmic axis: an error of a micrometre is a formation reached.
const LOG_FLOOR: f64 = 1e-6;

/// How the value axes are scaled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scale {
    /// From zero, linear.
    #[default]
    Linear,
    /// Logarithmic, from [`LOG_FLOOR`]: the settled part of a run stays readable.
    Log,
}

/// One curve of a panel.
struct Curve {
    label: &'static str,
    colour: RGBColor,
    value: fn(&ErrorSample) -> f64,
}

/// One panel.
struct Panel {
    caption: &'static str,
    y_desc: &'static str,
    curves: Vec<Curve>,
    /// Errors follow the figure's scale; the effort is always linear.
    scaled: bool,
}

/// The panels the figure shows for `errors`: the followers' only if any was ever active.
fn panels(errors: &[ErrorSample]) -> Vec<Panel> {
    let mut panels = vec![Panel {
        caption: "leaders: slot error (RMS distance to their slots) and ‖ξ_L‖ of eq. (15)",
        y_desc: "error (m)",
        curves: vec![
            Curve {
                label: "slot error",
                colour: role_colour(Role::Leader),
                value: |e| e.slot,
            },
            Curve {
                label: "‖ξ_L‖",
                colour: RGBColor(148, 103, 189),
                value: |e| e.formation,
            },
        ],
        scaled: true,
    }];
    if errors.iter().any(|e| e.containment.is_finite()) {
        panels.push(Panel {
            caption: "followers: ‖ς_F‖ of eq. (23)",
            y_desc: "‖ς_F‖ (m)",
            curves: vec![Curve {
                label: "‖ς_F‖",
                colour: role_colour(Role::Follower),
                value: |e| e.containment,
            }],
            scaled: true,
        });
    }
    panels.push(Panel {
        caption: "control effort: mean ‖u_i‖",
        y_desc: "speed (m/s)",
        curves: vec![
            Curve {
                label: "leaders",
                colour: role_colour(Role::Leader),
                value: |e| e.leader_speed,
            },
            Curve {
                label: "active followers",
                colour: role_colour(Role::Follower),
                value: |e| e.follower_speed,
            },
        ],
        scaled: false,
    });
    panels
}

/// Draws `errors.png` at `path`, its error axes scaled as `scale` says.
pub fn draw(path: &Path, summary: &Summary, errors: &[ErrorSample], scale: Scale) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "{} (seed {}): errors and control effort",
        summary.scenario, summary.seed
    );
    let body = root.titled(&title, (FONT, 24))?;
    let events: Vec<(&Event, RGBColor)> = summary
        .events
        .iter()
        .filter_map(|e| Some((e, colour_of(&e.kind)?)))
        .collect();
    let panels = panels(errors);
    for (area, panel) in body.split_evenly((panels.len(), 1)).iter().zip(&panels) {
        let scale = if panel.scaled { scale } else { Scale::Linear };
        draw_panel(area, panel, scale, errors, &events)?;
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

/// The value axis for `values` on `scale`: from zero (or the log floor) to above the largest
/// finite value, with room for the event labels.
fn value_range(values: impl Iterator<Item = f64>, scale: Scale) -> Range<f64> {
    let max = values.filter(|v| v.is_finite()).fold(0.0, f64::max);
    match scale {
        Scale::Linear => 0.0..if max > 0.0 { max * 1.3 } else { 1.0 },
        Scale::Log => LOG_FLOOR..(max * 3.0).max(LOG_FLOOR * 10.0),
    }
}

/// `series` cut into the runs of finite values, each value held inside `range`: a gap in the
/// data is a gap in the line, and no stroke leaves the panel.
fn segments(series: impl Iterator<Item = (f64, f64)>, range: &Range<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (t, v) in series {
        if v.is_finite() {
            let last = out.last_mut().expect("never empty");
            last.push((t, v.clamp(range.start, range.end)));
        } else if !out.last().is_some_and(Vec::is_empty) {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// Draws one panel into `area`: its curves, then the `events` within its time range.
fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    panel: &Panel,
    scale: Scale,
    errors: &[ErrorSample],
    events: &[(&Event, RGBColor)],
) -> Result<()> {
    let (t0, t1) = time_range(errors);
    let values = panel.curves.iter().flat_map(|c| errors.iter().map(c.value));
    let range = value_range(values, scale);
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(panel.caption, (FONT, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(72);
    let time = t0..t1;
    match scale {
        Scale::Linear => {
            let chart = builder.build_cartesian_2d(time, range.clone())?;
            draw_into(chart, panel, errors, events, &range)
        }
        Scale::Log => {
            let chart = builder.build_cartesian_2d(time, range.clone().log_scale())?;
            draw_into(chart, panel, errors, events, &range)
        }
    }
}

/// Draws a panel's mesh, curves, events and legend into a built chart, linear or logarithmic.
fn draw_into<'a, 'b: 'a, Y>(
    mut chart: ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, Y>>,
    panel: &Panel,
    errors: &[ErrorSample],
    events: &[(&Event, RGBColor)],
    range: &Range<f64>,
) -> Result<()>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let (t0, t1) = time_range(errors);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(panel.y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE)
        .draw()?;
    for curve in &panel.curves {
        let colour = curve.colour;
        let series = errors.iter().map(|e| (e.t, (curve.value)(e)));
        let mut labelled = false;
        for segment in segments(series, range) {
            let drawn = chart.draw_series(LineSeries::new(segment, colour.stroke_width(2)))?;
            if !std::mem::replace(&mut labelled, true) {
                drawn.label(curve.label).legend(move |(x, y)| {
                    PathElement::new([(x - 10, y), (x + 10, y)], colour.stroke_width(2))
                });
            }
        }
    }
    let mut in_legend = BTreeSet::new();
    let within = events.iter().filter(|(e, _)| (t0..=t1).contains(&e.t));
    let (bottom, top) = (range.start, range.end);
    for (i, &(event, colour)) in within.enumerate() {
        let line = [(event.t, bottom), (event.t, top)];
        let anno = chart.draw_series(DashedLineSeries::new(line, 6, 4, colour.stroke_width(1)))?;
        if in_legend.insert(event.kind.as_str()) {
            anno.label(event.kind.as_str())
                .legend(move |(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], colour));
        }
        // Labels in the top part of the panel, a row lower for each next event.
        let row = 0.97 - 0.05 * (i % LABEL_ROWS) as f64;
        let height = bottom + (top - bottom) * row;
        let height = if bottom > 0.0 {
            bottom * (top / bottom).powf(row)
        } else {
            height
        };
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

    fn sample(t: f64, v: f64) -> ErrorSample {
        ErrorSample {
            t,
            formation: v,
            slot: v,
            containment: f64::NAN,
            leader_speed: 0.0,
            follower_speed: 0.0,
            reversals_per_s: 0.0,
        }
    }

    #[test]
    fn marks_only_the_listed_kinds() {
        assert!(colour_of("kill").is_some() && colour_of("reformed").is_some());
        assert!(colour_of("clustered").is_some() && colour_of("switch").is_some());
        assert!(colour_of("contained").is_none() && colour_of("rejected_control").is_none());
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
        assert_eq!(
            time_range(&[sample(0.0, 1.0), sample(4.0, 2.0)]),
            (0.0, 4.0)
        );
        assert_eq!(time_range(&[sample(2.0, 1.0)]), (2.0, 3.0));
        let linear = value_range([1.0, f64::NAN, 2.0].into_iter(), Scale::Linear);
        assert!(linear.start == 0.0 && (linear.end - 2.6).abs() < 1e-12);
        assert_eq!(
            value_range([f64::NAN, 0.0].into_iter(), Scale::Linear),
            0.0..1.0
        );
        let log = value_range([1e-15, 2.0].into_iter(), Scale::Log);
        assert!(log.start == LOG_FLOOR && (log.end - 6.0).abs() < 1e-12);
    }

    #[test]
    fn gaps_split_the_line_and_values_stay_in_the_panel() {
        let series = [
            (0.0, f64::NAN),
            (1.0, 5.0),
            (2.0, f64::NAN),
            (3.0, 1e-12),
            (4.0, 9.0),
        ];
        let cut = segments(series.into_iter(), &(LOG_FLOOR..6.0));
        assert_eq!(
            cut,
            vec![vec![(1.0, 5.0)], vec![(3.0, LOG_FLOOR), (4.0, 6.0)]]
        );
    }

    #[test]
    fn the_followers_panel_is_left_out_when_none_was_active() {
        assert_eq!(panels(&[sample(0.0, 1.0)]).len(), 2);
        let with = ErrorSample {
            containment: 0.5,
            ..sample(0.0, 1.0)
        };
        assert_eq!(panels(&[with]).len(), 3);
    }
}
