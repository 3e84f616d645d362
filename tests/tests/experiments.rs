//! `corral experiment`: sweeps of real runs, paired by seed, whose results depend on neither the
//! number of trials at once nor the transport, that survive a failing trial, resume after an
//! interruption without leaving processes or shared memory behind, and show the paper's trends.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use corral_tests::{Scratch, binary, corral, exclusive, processes_mentioning};

/// Two values of Q/R, three trials each, on ten rescuers for `seconds` s, under the paper's law
/// (one rescuer hears the explorer and pins the team, unit weights), whose trends Figs. 10a and
/// 10b show.
fn small_sweep(seconds: f64) -> String {
    format!(
        r#"description = "Q/R, small"
base = "rescue10"
trials = 3
metric = "settling_time_s"
[set]
"run.duration_s" = {seconds}
"agent.target_relay" = false
"agent.gains.delay_aware" = false
[[axis]]
name = "Q/R"
variants = [
  {{ label = "0.01", set = {{ "agent.gains.q" = 0.001 }} }},
  {{ label = "0.2", set = {{ "agent.gains.q" = 0.02 }} }},
]
"#
    )
}

/// Writes `text` as an experiment file into `dir` and returns its path.
fn experiment_file(dir: &Scratch, text: &str) -> String {
    let path = dir.join("sweep.toml");
    std::fs::write(&path, text).expect("the experiment can be written");
    path.to_str().expect("a UTF-8 path").to_string()
}

/// `corral experiment FILE --out OUT EXTRA…`; returns whether it succeeded and its stderr.
fn sweep(file: &str, out: &Path, extra: &[&str]) -> (bool, String) {
    let out_arg = out.to_str().expect("a UTF-8 path");
    let mut args = vec!["experiment", file, "--out", out_arg];
    args.extend_from_slice(extra);
    let o = corral(&args);
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `trials.csv` without its wall_s column, the only one that depends on the machine.
fn rows_without_wall_time(out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("trials.csv")).expect("trials.csv exists");
    let header: Vec<&str> = text.lines().next().expect("a header").split(',').collect();
    let wall = header
        .iter()
        .position(|c| *c == "wall_s")
        .expect("a wall_s column");
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(wall);
            f.join(",")
        })
        .collect()
}

fn column(out: &Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("trials.csv")).expect("trials.csv exists");
    let header: Vec<&str> = text.lines().next().expect("a header").split(',').collect();
    let k = header.iter().position(|c| *c == name).expect("the column");
    text.lines()
        .skip(1)
        .map(|l| l.split(',').nth(k).unwrap_or_default().to_string())
        .collect()
}

#[test]
fn a_sweep_is_the_same_with_one_or_two_trials_at_once_and_in_memory() {
    let _one = exclusive();
    let dir = Scratch::new("sweep");
    let file = experiment_file(&dir, &small_sweep(40.0));
    let (one, two, memory) = (dir.join("one"), dir.join("two"), dir.join("memory"));
    for (out, extra) in [
        (&one, &["--jobs", "1"][..]),
        (&two, &["--jobs", "2"][..]),
        (&memory, &["--transport", "memory"][..]),
    ] {
        let (ok, err) = sweep(&file, out, extra);
        assert!(ok, "the sweep failed: {err}");
    }
    let rows = rows_without_wall_time(&one);
    assert_eq!(rows.len(), 1 + 6, "a header and 2 × 3 trials");
    assert_eq!(
        rows,
        rows_without_wall_time(&two),
        "--jobs changed trials.csv"
    );
    assert_eq!(
        rows,
        rows_without_wall_time(&memory),
        "the transport changed trials.csv"
    );
    let curves = |out: &Path| std::fs::read(out.join("curves.csv")).expect("curves.csv exists");
    assert!(curves(&one) == curves(&two) && curves(&one) == curves(&memory));
    // Paired: trial i has the same seed under both values.
    let seeds = column(&one, "seed");
    assert_eq!(seeds, ["1", "2", "3", "1", "2", "3"]);
    assert!(column(&one, "status").iter().all(|s| s == "ok"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("experiment.json")).unwrap())
            .unwrap();
    assert_eq!(report["failed"], 0);
    assert_eq!(report["variants"][1]["ok"], 3);
    // At Q/R = 0.01 no trial settles within 40 s, at 0.2 every one does (below).
    assert_eq!(report["variants"][0]["missing"]["settling_time_s"], 3);
    assert!(report["variants"][1]["stats"]["settling_time_s"]["median"].is_number());
    assert!(one.join("experiment.png").exists());
    // `corral plot` redraws the figure from the CSV files.
    std::fs::remove_file(one.join("experiment.png")).unwrap();
    let o = corral(&["plot", one.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(one.join("experiment.png").exists());
}

/// Settling times of `column` in `out`, a trial that did not settle counting as never.
fn settling_times(out: &Path) -> Vec<f64> {
    column(out, "settling_time_s")
        .iter()
        .map(|s| s.parse().unwrap_or(f64::INFINITY))
        .collect()
}

#[test]
fn settling_is_faster_on_a_better_connected_graph_and_at_a_larger_q_over_r() {
    // Figs. 10a and 10b's trends, on ten rescuers of whom one hears the explorer (as in the
    // paper). On the line (k = 1) the explorer's position reaches the far rescuers through up
    // to nine others, each step a consensus of two neighbours; on the complete graph (k = 9)
    // through one: every trial settles (slot error below 5 cm for 1 s) much later on the line
    // (measured: 45-58 s against 30-40 s over six seeds). At Q/R = 0.2 the linear gain
    // |k| = sqrt(Q/R) and the coupling's growth are 4.5 and 20 times those at 0.01, and the
    // consensus the formation settles by is slow enough for that gain to matter (measured: 7
    // of 8 trials settled within 40 s at 0.2, none at 0.01).
    let dir = Scratch::new("trends");
    let connectivity = small_sweep(70.0)
        .replace("name = \"Q/R\"", "name = \"k\"")
        .replace(
            "{ \"agent.gains.q\" = 0.001 }",
            "{ \"net.graph\" = { kind = \"harary\", k = 1 } }",
        )
        .replace(
            "{ \"agent.gains.q\" = 0.02 }",
            "{ \"net.graph\" = { kind = \"harary\", k = 9 } }",
        );
    for (text, what) in [
        (connectivity, "k = 9 against the line"),
        (small_sweep(40.0), "Q/R 0.2 against 0.01"),
    ] {
        let file = experiment_file(&dir, &text);
        let out = dir.join("out");
        let _ = std::fs::remove_dir_all(&out);
        let (ok, err) = sweep(&file, &out, &["--transport", "memory"]);
        assert!(ok, "{err}");
        let settled = settling_times(&out);
        let (slow, fast) = settled.split_at(3);
        for (slow, fast) in slow.iter().zip(fast) {
            assert!(fast < slow, "{what}: settled at {fast} s against {slow} s");
        }
    }
}

#[test]
fn a_failing_trial_is_recorded_and_the_sweep_goes_on() {
    let _one = exclusive();
    let dir = Scratch::new("sweep-fail");
    // The second variant runs 10⁵ s of simulated time (10⁷ ticks): far beyond a 10 s trial
    // timeout on any machine, while the first's 5 s take about a second (three at once on two
    // cores: 2-3 s).
    let text = small_sweep(5.0).replace(
        "\"agent.gains.q\" = 0.02 }",
        "\"agent.gains.q\" = 0.02, \"run.duration_s\" = 100000.0 }",
    );
    let file = experiment_file(&dir, &text);
    let out = dir.join("out");
    let (ok, err) = sweep(&file, &out, &["--jobs", "3", "--trial-timeout-s", "10"]);
    assert!(!ok, "a sweep with failed trials must exit non-zero");
    assert!(err.contains("3 trial(s) failed"), "{err}");
    let status = column(&out, "status");
    assert_eq!(&status[..3], ["ok", "ok", "ok"]);
    assert!(
        status[3..].iter().all(|s| s.starts_with("timeout")),
        "{status:?}"
    );
    assert!(
        column(&out, "settling_time_s")[3..]
            .iter()
            .all(String::is_empty)
    );
}

/// Files of any run in /dev/shm (while this test holds the lock, no other run is live).
fn shared_memory_of_runs() -> Vec<String> {
    let mut found = Vec::new();
    let mut dirs = vec![std::path::PathBuf::from("/dev/shm")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            if e.path().is_dir() {
                dirs.push(e.path());
            } else if e.file_name().to_string_lossy().starts_with("corral_") {
                found.push(e.path().display().to_string());
            }
        }
    }
    found
}

#[test]
fn an_interrupted_sweep_resumes_to_the_same_result_and_leaves_nothing_behind() {
    let _one = exclusive();
    let dir = Scratch::new("sweep-resume");
    let file = experiment_file(&dir, &small_sweep(10.0));
    let (whole, resumed) = (dir.join("whole"), dir.join("resumed"));
    let (ok, err) = sweep(&file, &whole, &["--jobs", "1"]);
    assert!(ok, "{err}");
    let resumed_arg = resumed.to_str().unwrap().to_string();
    let mut child = Command::new(binary("corral"))
        .args(["experiment", &file, "--out", &resumed_arg, "--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("corral starts");
    // Interrupt it once the first trial is kept and the second is running.
    let started = Instant::now();
    let results = resumed.join("results");
    while std::fs::read_dir(&results).map_or(0, |d| {
        d.flatten()
            .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
            .count()
    }) < 1
    {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no trial finished"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().expect("corral ends");
    assert!(!status.success(), "an interrupted sweep exits non-zero");
    assert!(
        processes_mentioning(&resumed_arg).is_empty(),
        "processes of the interrupted sweep are left"
    );
    assert_eq!(
        shared_memory_of_runs(),
        Vec::<String>::new(),
        "files of its runs are left"
    );
    let kept = std::fs::read_dir(&results)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
        .count();
    assert!((1..6).contains(&kept), "{kept} trials kept");
    let (ok, err) = sweep(&file, &resumed, &["--jobs", "1"]);
    assert!(ok, "{err}");
    assert_eq!(
        rows_without_wall_time(&whole),
        rows_without_wall_time(&resumed)
    );
}

#[test]
fn bad_experiment_files_are_refused_naming_the_field() {
    let dir = Scratch::new("sweep-bad");
    for (text, named) in [
        (
            small_sweep(5.0).replace("trials = 3", "trials = 0"),
            "trials",
        ),
        (
            small_sweep(5.0).replace("agent.gains.q", "agent.gains.qq"),
            "qq",
        ),
        (
            small_sweep(5.0).replace("metric = ", "bogus = 1\nmetric = "),
            "bogus",
        ),
    ] {
        let file = experiment_file(&dir, &text);
        let (ok, err) = sweep(&file, &dir.join("out"), &[]);
        assert!(!ok, "accepted:\n{text}");
        assert!(err.contains(named) && err.contains("sweep.toml"), "{err}");
        assert!(
            !dir.join("out").join("trials.csv").exists(),
            "no trial may run"
        );
    }
    let o = corral(&["experiments"]);
    let listed = String::from_utf8_lossy(&o.stdout);
    for name in [
        "delay",
        "connectivity",
        "qr",
        "loss",
        "switching",
        "jitter",
        "scale",
    ] {
        assert!(listed.contains(name), "{listed}");
    }
}

/// Two values of Q/R by two laws, three trials each, for 22 s (long enough for the robust
/// law to settle, at about 18-19 s): a two-axis sweep for shards.
fn two_axis_sweep() -> String {
    small_sweep(22.0).replace(
        "\"agent.target_relay\" = false\n\"agent.gains.delay_aware\" = false\n",
        "",
    ) + r#"[[axis]]
name = "law"
variants = [
  { label = "paper", set = { "agent.target_relay" = false, "agent.gains.delay_aware" = false } },
  { label = "robust", set = { "agent.target_relay" = true, "agent.gains.delay_aware" = true } },
]
"#
}

/// `corral ARGS…`: whether it succeeded, its stdout and its stderr.
fn corral_says(args: &[&str]) -> (bool, String, String) {
    let o = corral(args);
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The outputs a merge must reproduce: trials.csv without its wall times, curves.csv,
/// experiment.json and the figure.
fn sweep_outputs(out: &Path) -> (Vec<String>, Vec<u8>, Vec<u8>, Vec<u8>) {
    let read = |name: &str| std::fs::read(out.join(name)).expect("a sweep output exists");
    (
        rows_without_wall_time(out),
        read("curves.csv"),
        read("experiment.json"),
        read("experiment.png"),
    )
}

/// Checks that the table of `stdout` shows, for every variant of `out`'s experiment.json, its
/// trials settled and the median and quartiles of its settling time as the report has them
/// (to the three digits the table prints).
fn assert_table_matches_report(stdout: &str, out: &Path) {
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("experiment.json")).unwrap())
            .unwrap();
    let close = |printed: &str, value: &serde_json::Value| {
        let (p, v) = (printed.parse::<f64>().unwrap(), value.as_f64().unwrap());
        (p - v).abs() <= (0.005 * v.abs()).max(5e-4)
    };
    for v in report["variants"].as_array().unwrap() {
        let labels: Vec<&str> = (v["labels"].as_array().unwrap().iter())
            .map(|l| l.as_str().unwrap())
            .collect();
        let row = stdout
            .lines()
            .find(|l| {
                let cells: Vec<&str> = l
                    .split("  ")
                    .map(str::trim)
                    .filter(|c| !c.is_empty())
                    .collect();
                cells.len() > labels.len() && cells[..labels.len()] == labels[..]
            })
            .unwrap_or_else(|| panic!("no row for {labels:?} in:\n{stdout}"));
        let cells: Vec<&str> = row
            .split("  ")
            .map(str::trim)
            .filter(|c| !c.is_empty())
            .collect();
        let settling = &v["stats"]["settling_time_s"];
        let total = v["ok"].as_u64().unwrap() + v["failed"].as_u64().unwrap();
        let settled = settling["count"].as_u64().unwrap_or(0);
        assert_eq!(cells[labels.len()], format!("{settled}/{total}"), "{row}");
        let numbers: Vec<&str> = cells[labels.len() + 1]
            .split(['[', ']', ',', ' '])
            .filter(|s| !s.is_empty())
            .collect();
        if settled == 0 {
            assert_eq!(numbers, ["-"], "{row}");
            continue;
        }
        for (printed, key) in numbers.iter().zip(["median", "q1", "q3"]) {
            assert!(
                close(printed, &settling[key]),
                "{key}: {printed} in {row}, {settling}"
            );
        }
    }
}

#[test]
fn the_shards_of_a_sweep_merge_into_the_unsharded_result() {
    let dir = Scratch::new("shards");
    let file = experiment_file(&dir, &two_axis_sweep());
    let memory = ["--transport", "memory"];
    let whole = dir.join("whole");
    let mut args = vec!["experiment", &file, "--out", whole.to_str().unwrap()];
    args.extend(memory);
    let (ok, stdout, err) = corral_says(&args);
    assert!(ok, "{err}");
    assert_table_matches_report(&stdout, &whole);
    let expected = sweep_outputs(&whole);
    assert_eq!(
        expected.0.len(),
        1 + 12,
        "a header and 4 variants × 3 trials"
    );
    // `corral plot` of the sweep prints the same table.
    let (ok, replot, err) = corral_says(&["plot", whole.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        replot.starts_with(stdout.lines().next().unwrap()),
        "{replot}"
    );
    assert_table_matches_report(&replot, &whole);
    for n in 1..=3 {
        let mut shards = Vec::new();
        for k in 1..=n {
            let out = dir.join(&format!("shard-{k}-of-{n}"));
            let shard = format!("{k}/{n}");
            let mut args = vec!["experiment", &file, "--out", out.to_str().unwrap()];
            args.extend(["--shard", &shard, "--quiet"]);
            args.extend(memory);
            let (ok, stdout, err) = corral_says(&args);
            assert!(ok, "shard {shard}: {err}");
            assert_eq!(stdout, "", "--quiet printed");
            shards.push(out.to_str().unwrap().to_string());
        }
        let merged = dir.join(&format!("merged-{n}"));
        let mut args = vec!["merge", "--out", merged.to_str().unwrap()];
        // Given in reverse: the order of the directories does not matter.
        args.extend(shards.iter().rev().map(String::as_str));
        let (ok, stdout, err) = corral_says(&args);
        assert!(ok, "merging {n} shards: {err}");
        assert_table_matches_report(&stdout, &merged);
        assert!(
            sweep_outputs(&merged) == expected,
            "{n} shards merged differ from the whole sweep"
        );
        let record: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(merged.join("merge.json")).unwrap())
                .unwrap();
        assert_eq!(record.as_array().unwrap().len(), n);
        assert_eq!(record[0]["transport"], "memory");
    }
}

#[test]
fn a_missing_duplicated_foreign_or_incomplete_shard_is_refused_by_name() {
    let dir = Scratch::new("shards-bad");
    let file = experiment_file(&dir, &small_sweep(5.0));
    let shard = |k: u32, n: u32, extra: &[&str]| {
        let out = dir.join(&format!("s{k}-{n}{}", extra.join("")));
        let out_arg = out.to_str().unwrap().to_string();
        let shard = format!("{k}/{n}");
        let mut args = vec!["experiment", &file, "--out", &out_arg, "--shard", &shard];
        args.extend(["--quiet", "--transport", "memory"]);
        args.extend(extra);
        let (ok, _, err) = corral_says(&args);
        assert!(ok, "{err}");
        out_arg
    };
    let (one, two, three) = (shard(1, 3, &[]), shard(2, 3, &[]), shard(3, 3, &[]));
    let foreign = shard(3, 3, &["--seed", "7"]);
    let out = dir.join("merged");
    let merge = |dirs: &[&str]| {
        let mut args = vec!["merge", "--out", out.to_str().unwrap()];
        args.extend(dirs);
        let (ok, _, err) = corral_says(&args);
        assert!(!ok, "merged {dirs:?}");
        assert!(
            !out.join("trials.csv").exists(),
            "a refused merge wrote trials.csv"
        );
        err
    };
    let err = merge(&[&one, &two]);
    assert!(err.contains("shard 3/3 is missing"), "{err}");
    let err = merge(&[&one, &two, &two, &three]);
    assert!(
        err.contains("shard 2/3 is given twice") && err.contains(&two),
        "{err}"
    );
    let err = merge(&[&one, &two, &foreign]);
    assert!(
        err.contains(&foreign) && err.contains("another experiment"),
        "{err}"
    );
    let whole = dir.join("whole");
    let (ok, _, err) = corral_says(&[
        "experiment",
        &file,
        "--out",
        whole.to_str().unwrap(),
        "--quiet",
        "--transport",
        "memory",
    ]);
    assert!(ok, "{err}");
    let err = merge(&[&one, &two, whole.to_str().unwrap()]);
    assert!(err.contains("not a shard"), "{err}");
    std::fs::remove_file(Path::new(&three).join("results").join("1-2.json")).unwrap();
    let err = merge(&[&one, &two, &three]);
    assert!(err.contains(&three) && err.contains("incomplete"), "{err}");
    // A shard's directory keeps to its shard: another one is refused before any trial runs.
    let (ok, _, err) = corral_says(&[
        "experiment",
        &file,
        "--out",
        &one,
        "--shard",
        "2/3",
        "--transport",
        "memory",
    ]);
    assert!(!ok && err.contains("shard 1/3, not of shard 2/3"), "{err}");
    for bad in ["0/3", "4/3", "x"] {
        let (ok, _, err) = corral_says(&["experiment", &file, "--shard", bad]);
        assert!(!ok && err.contains("K/N"), "{bad}: {err}");
    }
}

#[test]
fn an_interrupted_shard_resumes_and_merges_to_the_unsharded_result() {
    let _one = exclusive();
    let dir = Scratch::new("shard-resume");
    let file = experiment_file(&dir, &small_sweep(20.0));
    let memory = ["--quiet", "--transport", "memory", "--jobs", "1"];
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec!["experiment", &file, "--out", out.to_str().unwrap()];
        args.extend(memory);
        args.extend(extra);
        let (ok, _, err) = corral_says(&args);
        assert!(ok, "{err}");
    };
    let whole = dir.join("whole");
    run(&whole, &[]);
    let (first, second) = (dir.join("first"), dir.join("second"));
    run(&second, &["--shard", "2/2"]);
    let first_arg = first.to_str().unwrap().to_string();
    let mut child = Command::new(binary("corral"))
        .args(["experiment", &file, "--out", &first_arg, "--shard", "1/2"])
        .args(memory)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("corral starts");
    // Interrupted once its first trial is kept (it owes four: trials 0 and 2 of two values).
    let results = first.join("results");
    let kept = || {
        std::fs::read_dir(&results).map_or(0, |d| {
            d.flatten()
                .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
                .count()
        })
    };
    let started = Instant::now();
    while kept() < 1 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no trial finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    assert!(!child.wait().expect("corral ends").success());
    let merged = dir.join("merged");
    let merge = |dirs: [&str; 2]| {
        let mut args = vec!["merge", "--quiet", "--out", merged.to_str().unwrap()];
        args.extend(dirs);
        corral_says(&args)
    };
    if kept() < 4 {
        let (ok, _, err) = merge([&first_arg, second.to_str().unwrap()]);
        assert!(!ok && err.contains("incomplete"), "{err}");
    }
    run(&first, &["--shard", "1/2"]);
    let (ok, _, err) = merge([&first_arg, second.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        sweep_outputs(&merged) == sweep_outputs(&whole),
        "the resumed shard's merge differs"
    );
}
