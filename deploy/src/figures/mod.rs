//! A run's PNG figures, drawn with plotters from the files of its directory:
//! `snapshots.png` (the arena at a few times) and `errors.png` (the team's errors and control
//! effort with the run's events). Text is set in the bundled DejaVu Sans (`deploy/assets/`), so no system font
//! is needed.

mod error_plot;
mod input;
mod markers;
mod snapshots;

pub use error_plot::Scale;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result, ensure};
use plotters::style::{FontStyle, RGBColor, register_font};

use input::Role;
pub(crate) use input::Scene;

/// The font family every text of the figures is set in.
pub(crate) const FONT: &str = "sans-serif";
/// DejaVu Sans, registered as [`FONT`].
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Draws the figures of the run in `dir` from its files, the error axes on `scale`; returns the
/// PNG paths written.
///
/// Reads `trace.csv`, `errors.csv`, `summary.json` and `scene.json`; writes `snapshots.png`
/// and `errors.png` into `dir`.
pub fn draw_run_figures(dir: &Path, scale: Scale) -> Result<Vec<PathBuf>> {
    register_bundled_font()?;
    let summary = input::read_summary(&dir.join("summary.json"))?;
    let scene = input::read_scene(&dir.join("scene.json"))?;
    let trace = input::read_trace(&dir.join("trace.csv"))?;
    let errors = input::read_errors(&dir.join("errors.csv"))?;
    let snapshots_png = dir.join("snapshots.png");
    snapshots::draw(&snapshots_png, &summary, &scene, &trace)
        .with_context(|| format!("cannot draw {}", snapshots_png.display()))?;
    let errors_png = dir.join("errors.png");
    error_plot::draw(&errors_png, &summary, &errors, scale)
        .with_context(|| format!("cannot draw {}", errors_png.display()))?;
    Ok(vec![snapshots_png, errors_png])
}

/// Registers the bundled font with plotters, once per process.
pub(crate) fn register_bundled_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let registered =
        *REGISTERED.get_or_init(|| register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    ensure!(
        registered,
        "the bundled assets/DejaVuSans.ttf is not a usable font"
    );
    Ok(())
}

/// A role's colour: targets red, leaders blue, followers green.
fn role_colour(role: Role) -> RGBColor {
    match role {
        Role::Target => RGBColor(214, 39, 40),
        Role::Leader => RGBColor(31, 119, 180),
        Role::Follower => RGBColor(44, 160, 44),
    }
}

#[cfg(test)]
mod tests {
    use std::fmt::Write as _;

    use super::*;

    /// A run directory under the system's temporary directory, removed when dropped.
    struct TempRun(PathBuf);

    impl TempRun {
        /// A new, empty run directory named after `test`.
        fn new(test: &str) -> TempRun {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos();
            let name = format!("corral-figures-{test}-{}-{nanos}", std::process::id());
            let dir = std::env::temp_dir().join(name);
            std::fs::create_dir_all(&dir).unwrap();
            TempRun(dir)
        }

        /// Writes `contents` into the run's `file`.
        fn write(&self, file: &str, contents: &str) {
            std::fs::write(self.0.join(file), contents).unwrap();
        }
    }

    impl Drop for TempRun {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    const SCENE: &str = r#"{"arena": {"min": [-12.0,-12.0], "max": [12.0,12.0]},
        "robot_radius": 0.05,
        "obstacles": [{"kind":"circle","center":[0,6],"radius":1.0},
                      {"kind":"box","center":[0,-6],"half_extents":[1.0,0.6]},
                      {"kind":"polygon","points":[[6,0],[8,0],[6,2]]}],
        "snapshots": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
        "home": {"position": [-8.0, 0.0], "radius": 2.0}}"#;

    const SUMMARY: &str = r#"{"scenario": "synthetic", "seed": 7, "transport": "memory",
        "events": [{"t": 0.5, "kind": "clustered"},
                   {"t": 1.0, "kind": "detect", "robot": 0, "detail": "target 0"},
                   {"t": 2.0, "kind": "formed"},
                   {"t": 2.5, "kind": "kill", "robot": 4},
                   {"t": 3.0, "kind": "reformed"},
                   {"t": 3.5, "kind": "join", "robot": 7},
                   {"t": 4.0, "kind": "home"},
                   {"t": 4.5, "kind": "something_new"}]}"#;

    /// Three robots of each role (targets 0–2, leaders 3–5, followers 6–8) over `seconds` s at
    /// `dt`: the leaders circle target 0 in cluster 0 and the followers drift towards them.
    fn trace(robots: u32, seconds: f64, dt: f64) -> String {
        let mut csv = String::from("t,robot,role,x,y,u_x,u_y,cluster\n");
        let ticks = (seconds / dt).round() as u32;
        for tick in 0..=ticks {
            let t = f64::from(tick) * dt;
            for id in 0..robots {
                let (role, cluster) = match id % 9 {
                    0..3 => ("target", -1),
                    3..6 => ("leader", 0),
                    _ => ("follower", 0),
                };
                let a = f64::from(id) * 0.7 + t * 0.3;
                let r = 2.0 + 8.0 * (-t / 3.0).exp() + f64::from(id % 3);
                let (x, y) = (r * a.cos(), r * a.sin());
                writeln!(csv, "{t:.2},{id},{role},{x},{y},0.1,-0.1,{cluster}").unwrap();
            }
        }
        csv
    }

    /// `errors.csv` decaying over `seconds` s at `dt`.
    fn errors(seconds: f64, dt: f64) -> String {
        let mut csv = String::from(crate::run::ERRORS_HEADER);
        let ticks = (seconds / dt).round() as u32;
        for tick in 0..=ticks {
            let t = f64::from(tick) * dt;
            let e = 5.0 * (-t).exp() + 0.05;
            // No agreed partition before 0.2 s: the leaders' errors are empty there.
            let xi = if t < 0.2 {
                String::new()
            } else {
                e.to_string()
            };
            writeln!(csv, "{t:.2},{xi},{xi},{},0.5,0.2,0", e * 0.6).unwrap();
        }
        csv
    }

    /// A complete synthetic run.
    fn synthetic_run(test: &str) -> TempRun {
        let run = TempRun::new(test);
        run.write("scene.json", SCENE);
        run.write("summary.json", SUMMARY);
        run.write("trace.csv", &trace(9, 5.0, 0.1));
        run.write("errors.csv", &errors(5.0, 0.1));
        run
    }

    /// The size of a PNG from its IHDR chunk, after checking the signature.
    fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
        assert_eq!(&bytes[12..16], b"IHDR");
        let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
        (be(16), be(20))
    }

    /// The length of a blank white PNG of `size`, encoded like the figures.
    fn blank_png_len(run: &TempRun, size: (u32, u32)) -> usize {
        use plotters::prelude::*;
        let path = run.0.join(format!("blank-{}x{}.png", size.0, size.1));
        let root = BitMapBackend::new(&path, size).into_drawing_area();
        root.fill(&WHITE).unwrap();
        root.present().unwrap();
        drop(root);
        std::fs::read(&path).unwrap().len()
    }

    /// Checks that `path` is a PNG of `size` with much more in it than a blank one.
    fn assert_drawn(run: &TempRun, path: &Path, size: (u32, u32)) {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(png_size(&bytes), size, "{}", path.display());
        let blank = blank_png_len(run, size);
        assert!(
            bytes.len() > 3 * blank,
            "{} has {} bytes, a blank one {blank}",
            path.display(),
            bytes.len()
        );
    }

    #[test]
    fn draws_both_figures() {
        let run = synthetic_run("both");
        let written = draw_run_figures(&run.0, Scale::Linear).unwrap();
        assert_eq!(
            written,
            [run.0.join("snapshots.png"), run.0.join("errors.png")]
        );
        assert_drawn(&run, &written[0], snapshots::SIZE);
        assert_drawn(&run, &written[1], error_plot::SIZE);
    }

    #[test]
    fn draws_without_snapshot_times_or_home() {
        let run = synthetic_run("defaults");
        let scene = r#"{"arena": {"min": [-12,-12], "max": [12,12]}, "robot_radius": 0.05,
            "obstacles": [], "snapshots": [], "home": null}"#;
        run.write("scene.json", scene);
        let written = draw_run_figures(&run.0, Scale::Linear).unwrap();
        assert_drawn(&run, &written[0], snapshots::SIZE);
    }

    #[test]
    fn a_malformed_trace_row_names_the_file_and_line() {
        let run = synthetic_run("malformed");
        let mut csv = trace(9, 0.2, 0.1);
        csv.push_str("0.30,0,target,1.0,oops,0,0,-1\n");
        run.write("trace.csv", &csv);
        let err = draw_run_figures(&run.0, Scale::Linear).unwrap_err();
        let lines = csv.lines().count();
        let message = err.to_string();
        assert!(message.contains("trace.csv"), "{message}");
        assert!(message.contains(&format!("line {lines}")), "{message}");
        assert!(
            format!("{err:#}").contains("y is not a valid number"),
            "{err:#}"
        );
    }

    #[test]
    fn a_missing_scene_names_the_file() {
        let run = synthetic_run("no-scene");
        std::fs::remove_file(run.0.join("scene.json")).unwrap();
        let err = draw_run_figures(&run.0, Scale::Linear).unwrap_err();
        assert!(err.to_string().contains("scene.json"), "{err:#}");
    }

    #[test]
    fn a_bad_errors_header_names_the_file() {
        let run = synthetic_run("errors-header");
        run.write("errors.csv", "t,formation\n0.00,1\n");
        let err = draw_run_figures(&run.0, Scale::Linear).unwrap_err();
        assert!(err.to_string().contains("errors.csv, line 1"), "{err:#}");
    }
}
