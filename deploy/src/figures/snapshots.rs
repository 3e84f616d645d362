//! `snapshots.png`: the arena at a few times, one panel each, like a paper's trajectory figure.

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::ops::Range;
use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use broker_free_net::geometry::ObstacleShape;
use corral_world::config::Arena;
use corral_world::hull::convex_hull;

use super::input::{Role, Scene, Summary, Trace, sample_at, samples_between};
use super::markers::{MARKERS, Marker, cluster_colour};
use super::{FONT, role_colour};

/// A point in the plane, as plotters takes it.
type Point = (f64, f64);

/// The figure's size in pixels.
pub const SIZE: (u32, u32) = (1500, 1060);
/// The height of the legend strip under the panels (px).
const LEGEND_PX: u32 = 46;
/// Robots are labelled with their ids in panels of at most this many robots.
const MAX_LABELLED: usize = 60;
/// How far back a robot's trail reaches (s).
const TRAIL_S: f64 = 15.0;
/// Panels when `scene.json` names no snapshot times.
const DEFAULT_PANELS: usize = 6;
/// A panel's margin around its chart (px).
const MARGIN: u32 = 8;
/// The height of a panel's x-axis labels and description (px).
const X_LABELS: u32 = 40;
/// The width of a panel's y-axis labels and description (px).
const Y_LABELS: u32 = 54;
/// The smallest marker radius (px); robots are drawn larger when their radius allows.
const MIN_MARKER_PX: f64 = 5.0;
/// Vertices of a circle's outline.
const CIRCLE_VERTICES: usize = 64;

/// A robot as a panel shows it.
struct Robot {
    id: u32,
    pos: Point,
    role: Role,
    cluster: Option<u32>,
    killed: bool,
    trail: Vec<Point>,
}

/// What one panel shows: the robots at a traced tick.
struct Panel {
    t: f64,
    robots: Vec<Robot>,
    /// Whether the leaders had agreed on a partition by then: before that each reports the
    /// cluster it chose alone, and no hull is drawn.
    agreed: bool,
}

/// Draws `snapshots.png` at `path`.
pub fn draw(path: &Path, summary: &Summary, scene: &Scene, trace: &Trace) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "{} (seed {}): robots, trails (last {TRAIL_S:.0} s) and cluster hulls",
        summary.scenario, summary.seed
    );
    let (body, strip) = root.split_vertically(SIZE.1 - LEGEND_PX);
    let body = body.titled(&title, (FONT, 26))?;
    let faults = Faults::of(summary);
    let times = snapshot_times(scene, trace);
    let areas = body.split_evenly(grid(times.len()));
    let panels: Vec<Panel> = times
        .iter()
        .map(|&t| panel_at(trace, &faults, trace.nearest_tick(t)))
        .collect();
    for (area, panel) in areas.iter().zip(&panels) {
        draw_panel(area, scene, panel)?;
    }
    let clusters: std::collections::BTreeSet<u32> = panels
        .iter()
        .flat_map(|p| cluster_hulls(p).into_keys())
        .collect();
    draw_legend(&strip, scene, &clusters)?;
    root.present()?;
    Ok(())
}

/// The legend strip under the panels: the markers, the home region and each cluster's colour.
fn draw_legend(
    strip: &DrawingArea<BitMapBackend<'_>, Shift>,
    scene: &Scene,
    clusters: &std::collections::BTreeSet<u32>,
) -> Result<()> {
    let y = (LEGEND_PX / 2) as i32;
    let mut x = 40;
    let font = (FONT, 15).into_font();
    let label = |strip: &DrawingArea<BitMapBackend<'_>, Shift>, x: &mut i32, text: &str| {
        strip.draw(&Text::new(text.to_string(), (*x + 14, y - 8), font.clone()))?;
        *x += 34 + 9 * text.chars().count() as i32;
        Ok::<(), anyhow::Error>(())
    };
    for (marker, text) in MARKERS {
        let fill = match marker {
            Marker::Star => role_colour(Role::Target),
            Marker::Diamond => role_colour(Role::Leader),
            _ => role_colour(Role::Follower),
        };
        strip.draw(&marker.shape((x, y), 7, fill))?;
        label(strip, &mut x, text)?;
    }
    if scene.home.is_some() {
        let style = RGBColor(230, 120, 0).stroke_width(2);
        strip.draw(&DashedPathElement::new(
            [(x - 10, y), (x + 10, y)],
            5,
            3,
            style,
        ))?;
        label(strip, &mut x, "home")?;
    }
    for &k in clusters {
        let c = cluster_colour(k);
        strip.draw(&Rectangle::new(
            [(x - 9, y - 6), (x + 9, y + 6)],
            c.mix(0.35).filled(),
        ))?;
        strip.draw(&Rectangle::new([(x - 9, y - 6), (x + 9, y + 6)], c))?;
        label(strip, &mut x, &format!("cluster of target {k}"))?;
    }
    Ok(())
}

/// What the summary's events say about who was down when, and when the leaders first agreed.
struct Faults {
    /// Per robot, its kills (`true`) and restarts (`false`) in time order.
    changes: BTreeMap<u32, Vec<(f64, bool)>>,
    first_agreed: Option<f64>,
}

impl Faults {
    fn of(summary: &Summary) -> Faults {
        let mut changes: BTreeMap<u32, Vec<(f64, bool)>> = BTreeMap::new();
        for e in &summary.events {
            let down = match e.kind.as_str() {
                "kill" => true,
                "restart" => false,
                _ => continue,
            };
            if let Some(robot) = e.robot {
                changes.entry(robot).or_default().push((e.t, down));
            }
        }
        changes
            .values_mut()
            .for_each(|c| c.sort_by(|a, b| a.0.total_cmp(&b.0)));
        let first_agreed = summary
            .events
            .iter()
            .filter(|e| e.kind == "clustered")
            .map(|e| e.t)
            .reduce(f64::min);
        Faults {
            changes,
            first_agreed,
        }
    }

    /// Whether `robot` was killed and not restarted at `t`.
    fn down(&self, robot: u32, t: f64) -> bool {
        self.changes.get(&robot).is_some_and(|c| {
            c.iter()
                .take_while(|&&(at, _)| at <= t)
                .last()
                .is_some_and(|&(_, down)| down)
        })
    }
}

/// The panels' times: the scene's, or evenly spaced over the trace.
fn snapshot_times(scene: &Scene, trace: &Trace) -> Vec<f64> {
    if !scene.snapshots.is_empty() {
        return scene.snapshots.clone();
    }
    let (first, last) = trace.span();
    let steps = (DEFAULT_PANELS - 1) as f64;
    (0..DEFAULT_PANELS)
        .map(|i| first + (last - first) * i as f64 / steps)
        .collect()
}

/// Rows and columns for `n` panels: as square as can be, wider than tall.
fn grid(n: usize) -> (usize, usize) {
    let n = n.max(1);
    let rows = (n as f64).sqrt().floor().max(1.0) as usize;
    (rows, n.div_ceil(rows))
}

/// The robots at the traced tick `t`: those traced then, and the killed ones where last seen.
fn panel_at(trace: &Trace, faults: &Faults, t: f64) -> Panel {
    let robots = trace
        .robots
        .iter()
        .filter_map(|(id, samples)| {
            let now = sample_at(samples, t)?;
            let killed = faults.down(*id, t);
            (now.t == t || killed).then(|| Robot {
                id: *id,
                pos: now.pos,
                role: now.role,
                cluster: now.cluster,
                killed,
                trail: samples_between(samples, t - TRAIL_S, t)
                    .iter()
                    .map(|s| s.pos)
                    .collect(),
            })
        })
        .collect();
    Panel {
        t,
        robots,
        agreed: faults.first_agreed.is_some_and(|a| a <= t),
    }
}

/// Draws one panel into `area`.
fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    scene: &Scene,
    panel: &Panel,
) -> Result<()> {
    let area = area.titled(&format!("t = {:.1} s", panel.t), (FONT, 20))?;
    let (w, h) = area.dim_in_pixel();
    let plot = (
        w.saturating_sub(2 * MARGIN + Y_LABELS),
        h.saturating_sub(2 * MARGIN + X_LABELS),
    );
    let (x, y, px_per_m) = equal_aspect(&scene.arena, plot);
    let mut chart = ChartBuilder::on(&area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_labels(7)
        .y_labels(7)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .disable_mesh()
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .draw()?;
    draw_scene(&mut chart, scene)?;
    draw_hulls(&mut chart, panel)?;
    for robot in &panel.robots {
        let colour = Marker::colour(robot.role, robot.cluster).mix(0.55);
        chart.draw_series([PathElement::new(robot.trail.as_slice(), colour)])?;
    }
    let marker = marker_px(scene.robot_radius, px_per_m, plot);
    draw_markers(&mut chart, panel, marker)?;
    Ok(())
}

/// Draws the arena's border, the obstacles in grey and the home region as a dashed circle.
fn draw_scene<'a, 'b: 'a>(chart: &mut PanelChart<'a, 'b>, scene: &Scene) -> Result<()> {
    let [x0, y0] = scene.arena.min;
    let [x1, y1] = scene.arena.max;
    chart.draw_series([Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1))])?;
    for obstacle in &scene.obstacles {
        let outline = obstacle_outline(obstacle);
        let fill = Polygon::new(outline.as_slice(), RGBColor(160, 160, 160).filled());
        chart.draw_series([fill])?;
        chart.draw_series([PathElement::new(closed(outline), RGBColor(90, 90, 90))])?;
    }
    if let Some(home) = &scene.home {
        let outline = closed(circle_outline(home.position, home.radius));
        let style = RGBColor(230, 120, 0).stroke_width(2);
        chart.draw_series([DashedPathElement::new(outline, 8, 5, style)])?;
    }
    Ok(())
}

/// Shades each cluster's hull in the cluster's colour.
fn draw_hulls<'a, 'b: 'a>(chart: &mut PanelChart<'a, 'b>, panel: &Panel) -> Result<()> {
    for (k, hull) in cluster_hulls(panel) {
        let colour = cluster_colour(k);
        chart.draw_series([Polygon::new(hull.as_slice(), colour.mix(0.2).filled())])?;
        chart.draw_series([PathElement::new(closed(hull), colour.mix(0.7))])?;
    }
    Ok(())
}

/// The chart of a panel.
type PanelChart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the robots' markers of radius `size` px, each labelled with its id in a panel of at
/// most [`MAX_LABELLED`] robots.
fn draw_markers<'a, 'b: 'a>(
    chart: &mut PanelChart<'a, 'b>,
    panel: &Panel,
    size: i32,
) -> Result<()> {
    let labelled = panel.robots.len() <= MAX_LABELLED;
    for r in &panel.robots {
        let marker = Marker::of(r.role, r.killed);
        let fill = Marker::colour(r.role, r.cluster);
        chart.draw_series([EmptyElement::at(r.pos) + marker.shape((0, 0), size, fill)])?;
        if labelled {
            let text = Text::new(r.id.to_string(), (size + 2, -size - 10), (FONT, 11));
            chart.draw_series([EmptyElement::at(r.pos) + text])?;
        }
    }
    Ok(())
}

/// The convex hull of each cluster's live leaders, by cluster.
fn cluster_hulls(panel: &Panel) -> BTreeMap<u32, Vec<Point>> {
    if !panel.agreed {
        return BTreeMap::new();
    }
    let mut clusters: BTreeMap<u32, Vec<Point>> = BTreeMap::new();
    for r in &panel.robots {
        if let (Role::Leader, false, Some(c)) = (r.role, r.killed, r.cluster) {
            clusters.entry(c).or_default().push(r.pos);
        }
    }
    clusters
        .into_iter()
        .map(|(k, points)| {
            let corners: Vec<[f64; 2]> = points.iter().map(|&(x, y)| [x, y]).collect();
            let hull = convex_hull(&corners).into_iter().map(|[x, y]| (x, y));
            (k, hull.collect())
        })
        .collect()
}

/// The radius (px) of a robot's marker: its body at `px_per_m`, at least [`MIN_MARKER_PX`] and
/// at most the width of the `plot` (px). Rasterizing a body wider than the picture would only
/// burn time outside it (seconds per panel for a 1,000 km robot).
fn marker_px(robot_radius: f64, px_per_m: f64, plot: (u32, u32)) -> i32 {
    let widest = f64::from(plot.0.max(plot.1)).max(MIN_MARKER_PX);
    (robot_radius * px_per_m)
        .clamp(MIN_MARKER_PX, widest)
        .round() as i32
}

/// Ranges that show `arena` (with a little room) at one scale on both axes in a plotting area
/// of `plot` pixels, and that scale (px per m).
fn equal_aspect(arena: &Arena, plot: (u32, u32)) -> (Range<f64>, Range<f64>, f64) {
    let (w, h) = (f64::from(plot.0.max(1)), f64::from(plot.1.max(1)));
    let span = |i: usize| (arena.max[i] - arena.min[i]) * 1.04;
    let centre = |i: usize| (arena.max[i] + arena.min[i]) / 2.0;
    let px_per_m = (w / span(0)).min(h / span(1));
    let (half_x, half_y) = (w / px_per_m / 2.0, h / px_per_m / 2.0);
    (
        centre(0) - half_x..centre(0) + half_x,
        centre(1) - half_y..centre(1) + half_y,
        px_per_m,
    )
}

/// An obstacle's outline.
fn obstacle_outline(obstacle: &ObstacleShape) -> Vec<Point> {
    match obstacle {
        ObstacleShape::Circle { center, radius } => circle_outline(*center, *radius),
        ObstacleShape::Box {
            center: [cx, cy],
            half_extents: [hx, hy],
        } => vec![
            (cx - hx, cy - hy),
            (cx + hx, cy - hy),
            (cx + hx, cy + hy),
            (cx - hx, cy + hy),
        ],
        // Its vertices may come in any order: the obstacle is their convex hull.
        ObstacleShape::Polygon { points } => convex_hull(points)
            .into_iter()
            .map(|[x, y]| (x, y))
            .collect(),
    }
}

/// A circle's outline as a polygon.
fn circle_outline([cx, cy]: [f64; 2], radius: f64) -> Vec<Point> {
    (0..CIRCLE_VERTICES)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / CIRCLE_VERTICES as f64;
            (cx + radius * a.cos(), cy + radius * a.sin())
        })
        .collect()
}

/// `outline` with its first point repeated at the end.
fn closed(mut outline: Vec<Point>) -> Vec<Point> {
    if let Some(&first) = outline.first() {
        outline.push(first);
    }
    outline
}

#[cfg(test)]
mod tests {
    use corral_world::events::Event;

    use super::*;

    #[test]
    fn a_restarted_robot_is_down_only_between_its_kill_and_its_restart() {
        let summary = Summary {
            scenario: "s".into(),
            seed: 1,
            events: vec![
                Event::new(0.1, "clustered", None),
                Event::new(40.0, "kill", Some(2)),
                Event::new(52.0, "restart", Some(2)),
            ],
        };
        let faults = Faults::of(&summary);
        assert!(!faults.down(2, 39.9));
        assert!(faults.down(2, 45.0));
        assert!(!faults.down(2, 60.0));
        assert!(!faults.down(3, 45.0));
        assert_eq!(faults.first_agreed, Some(0.1));
    }

    #[test]
    fn grids_are_wider_than_tall() {
        assert_eq!(grid(6), (2, 3));
        assert_eq!(grid(4), (2, 2));
        assert_eq!(grid(3), (1, 3));
        assert_eq!(grid(1), (1, 1));
        assert_eq!(grid(0), (1, 1));
    }

    #[test]
    fn markers_are_bodies_to_scale_within_the_plot() {
        assert_eq!(marker_px(0.5, 20.0, (400, 300)), 10);
        assert_eq!(marker_px(0.05, 20.0, (400, 300)), MIN_MARKER_PX as i32);
        assert_eq!(marker_px(1e9, 20.0, (400, 300)), 400);
        assert_eq!(marker_px(1e9, 20.0, (0, 0)), MIN_MARKER_PX as i32);
    }

    #[test]
    fn equal_aspect_keeps_one_scale() {
        let arena = Arena {
            min: [-10.0, -5.0],
            max: [10.0, 5.0],
        };
        let (x, y, s) = equal_aspect(&arena, (400, 400));
        assert!((400.0 / (x.end - x.start) - s).abs() < 1e-9);
        assert!((400.0 / (y.end - y.start) - s).abs() < 1e-9);
        assert!(x.start < -10.0 && x.end > 10.0 && y.start < -5.0 && y.end > 5.0);
        assert!((x.end - x.start - 20.8).abs() < 1e-9);
    }

    #[test]
    fn outlines() {
        let square = obstacle_outline(&ObstacleShape::Box {
            center: [0.0, -1.0],
            half_extents: [1.0, 0.5],
        });
        assert_eq!(
            square,
            [(-1.0, -1.5), (1.0, -1.5), (1.0, -0.5), (-1.0, -0.5)]
        );
        let circle = circle_outline([1.0, 2.0], 3.0);
        assert_eq!(circle.len(), CIRCLE_VERTICES);
        assert!(circle.iter().all(|&(x, y)| {
            (((x - 1.0).powi(2) + (y - 2.0).powi(2)).sqrt() - 3.0).abs() < 1e-9
        }));
        assert_eq!(
            closed(vec![(0.0, 0.0), (1.0, 0.0)]).last(),
            Some(&(0.0, 0.0))
        );
    }
}
