//! Robots a user can find and kill by hand: while a run through processes is live, `pids.json`
//! maps every robot to its process, each agent's command line and process name say which robot
//! it is, and a robot killed from outside with SIGKILL (no fault in the scenario) is noticed on
//! the realtime clock as on the lockstep one: a `crashed` event, its body stopped, and the
//! survivors' formation `reformed` after it.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use corral_tests::{Scratch, binary, eventually, leftovers, run_name, summary, trace_rows};
use serde_json::Value;

/// A `corral run` in the background, ended (SIGTERM: the launcher then ends its children and
/// the world removes the run's files) if the test stops before the run does.
struct Background(Child);

impl Drop for Background {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
            let _ = self.0.wait();
        }
    }
}

/// `pids.json` of the run in `dir`, if it is there and whole.
fn pids(dir: &Path) -> Option<Value> {
    let text = std::fs::read_to_string(dir.join("pids.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// The command line of process `pid`, split at its NUL bytes.
fn command_line(pid: i64) -> Vec<String> {
    let bytes = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
    bytes
        .split(|&b| b == 0)
        .filter(|arg| !arg.is_empty())
        .map(|arg| String::from_utf8_lossy(arg).into_owned())
        .collect()
}

#[test]
fn a_robot_found_by_its_pid_and_killed_by_hand_is_noticed_on_the_realtime_clock() {
    let dir = Scratch::new("by-hand");
    // Fig. 5's hexagon of leaders 1 to 6, 15 s on the wall clock.
    let scenario = include_str!("../../deploy/scenarios/formation.toml")
        .replace("duration_s = 40.0", "duration_s = 15.0");
    let path = dir.write("formation15.toml", &scenario);
    let out = dir.join("out");
    let run = Background(
        Command::new(binary("corral"))
            .args([
                "run",
                path.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .args(["--clock", "realtime"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // Every robot is listed once the world ticks: 1 target, 6 leaders, 2 followers.
    let mut live = Value::Null;
    let ticking = eventually(Duration::from_secs(60), || {
        live = pids(&out).unwrap_or(Value::Null);
        live["state"] == "running" && live["robots"].as_object().is_some_and(|r| r.len() == 9)
    });
    assert!(
        ticking,
        "pids.json never listed the 9 robots of a ticking run: {live}"
    );
    let name = live["run"].as_str().expect("the run's name").to_string();
    for (id, pid) in live["robots"].as_object().unwrap() {
        let args = command_line(pid.as_i64().unwrap());
        assert!(args[0].ends_with("corral-agent"), "robot {id}: {args:?}");
        assert_eq!(args[1..], [format!("r{id}"), name.clone()], "robot {id}");
    }
    let world = live["world"].as_i64().unwrap();
    assert!(command_line(world)[0].ends_with("corral-world"));
    let robot5 = live["robots"]["5"].as_i64().unwrap();
    let comm = std::fs::read_to_string(format!("/proc/{robot5}/comm")).unwrap();
    assert_eq!(comm.trim_end(), "corral-r5");

    // As a user would: kill -9 robot 5.
    // SAFETY: a plain kill(2) of a pid read from the run's own file.
    assert_eq!(unsafe { libc::kill(robot5 as i32, libc::SIGKILL) }, 0);
    // The run notices while it is live: the world finds the robot's node dead and the launcher
    // drops it from the file (the deadline is 200 ms of silence; 10 s is slack for a loaded
    // machine).
    let dropped = eventually(Duration::from_secs(10), || {
        pids(&out).is_some_and(|p| p["robots"].get("5").is_none() && p["robots"].get("4").is_some())
    });
    assert!(dropped, "pids.json still lists robot 5: {:?}", pids(&out));

    let mut run = run;
    let status = run.0.wait().unwrap();
    assert!(status.success(), "the run failed");
    assert!(
        pids(&out).is_none() && !out.join("pids.json").exists(),
        "pids.json outlives the run"
    );
    let s = summary(&out);
    let events = s["events"].as_array().unwrap();
    let of_5 = |kind: &str| {
        events
            .iter()
            .filter(|e| e["kind"] == kind && e["robot"] == 5)
            .map(|e| e["t"].as_f64().unwrap())
            .collect::<Vec<f64>>()
    };
    let crashed = of_5("crashed");
    assert_eq!(
        crashed.len(),
        1,
        "one crashed event for robot 5: {events:?}"
    );
    assert!(of_5("kill").is_empty(), "no fault was in the scenario");
    let t_crash = crashed[0];
    assert!(
        events
            .iter()
            .any(|e| e["kind"] == "reformed" && e["t"].as_f64().unwrap() > t_crash),
        "no formation after the crash at {t_crash} s: {events:?}"
    );
    // Its body stopped where it was: every position of robot 5 after the crash is the same.
    let after: Vec<[f64; 2]> = trace_rows(&out)
        .into_iter()
        .filter(|r| r.robot == 5 && r.t > t_crash)
        .map(|r| r.position)
        .collect();
    assert!(
        !after.is_empty() && after.iter().all(|p| *p == after[0]),
        "robot 5 moved after its crash"
    );
    // The launcher reaped it as killed; everyone else ended cleanly.
    assert_eq!(s["processes"]["killed"], 1, "{}", s["processes"]);
    assert_eq!(s["processes"]["exited_clean"], 9, "{}", s["processes"]);
    assert!(leftovers(&run_name(&out)).is_empty());
}
