//! Every stage of the link model at once in whole runs (tests/data/lossy_radio.toml: range
//! loss, a bad radio and a slow one-way link as overrides, duplicates, a capacity per link and
//! tick): through processes the run is the in-process reference's, and summary.json's `net`
//! counts every stage and balances.

use std::path::Path;

use corral_tests::{Scratch, assert_processes_match_the_reference, link_counts, run_scenario};

fn scenario() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/lossy_radio.toml");
    path.to_str().expect("a UTF-8 path").to_owned()
}

#[test]
fn every_stage_of_the_link_model_is_the_same_through_processes_and_its_counts_balance() {
    let (p, m) = (Scratch::new("link-proc"), Scratch::new("link-mem"));
    let sp = run_scenario(
        &scenario(),
        "1",
        "iceoryx2",
        &["--deadline-ms", "5000", "--no-figures"],
        p.path(),
    );
    let sm = run_scenario(&scenario(), "1", "memory", &["--no-figures"], m.path());
    assert_processes_match_the_reference(p.path(), m.path());
    assert_eq!(
        link_counts(&sp["net"]),
        link_counts(&sm["net"]),
        "(sent, delivered, dropped, duplicated, congested, in flight) differ"
    );
    for s in [&sp, &sm] {
        // Every packet sent is lost or let through; one let through is one copy, or two if
        // duplicated; every copy is congested, delivered or still travelling at the end.
        let [sent, delivered, dropped, duplicated, congested, in_flight] = link_counts(&s["net"]);
        assert_eq!(
            sent + duplicated,
            dropped + congested + delivered + in_flight,
            "{}",
            s["net"]
        );
        assert!(
            dropped > 0 && duplicated > 0 && congested > 0 && in_flight > 0,
            "{}",
            s["net"]
        );
        // Duplicates come at 10 % of the packets let through: a binomial count within 5
        // standard deviations (seed 1 lets 37 875 through: 3 788 ± 292).
        let through = (sent - dropped) as f64;
        let half_width = 5.0 * (through * 0.1 * 0.9).sqrt();
        assert!(
            (duplicated as f64 - 0.1 * through).abs() < half_width,
            "{duplicated} duplicates of {through} packets let through"
        );
        assert_eq!(s["net"]["rejected"]["malformed"], 0);
        assert_eq!(s["safety"]["collisions"], 0);
    }
}
