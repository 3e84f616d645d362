//! The link model's range-dependent radio, duplicates, capacity and per-link overrides deliver
//! what their configuration promises, and a configuration that cannot be used is refused naming
//! its field.

use broker_free_net::link::{
    Admission, Fate, Inbox, Jitter, LinkConfig, LinkModel, LinkOverride, LinkParams, Loss,
};

/// A model for `receiver` among `n` robots at dt = 0.01 s; the configurations used here are
/// valid.
fn model(config: &LinkConfig, seed: u64, receiver: u32, n: usize) -> LinkModel {
    LinkModel::new(config.clone(), seed, 0.01, receiver, n).expect("valid link configuration")
}

/// Whether `count` successes of `n` trials are within `sigmas` standard deviations of a
/// Binomial(n, p) mean; the normal approximation holds for every case below (n p (1 − p) > 500).
fn within_binomial(count: u64, n: u64, p: f64, sigmas: f64) -> Result<(), String> {
    let (n, count) = (n as f64, count as f64);
    let half_width = sigmas * (n * p * (1.0 - p)).sqrt();
    if (count - n * p).abs() <= half_width {
        Ok(())
    } else {
        Err(format!("{count} of {n}, expected {} ± {half_width}", n * p))
    }
}

#[test]
fn range_loss_follows_the_logistic_path_loss_curve() {
    let (d50_m, width_m) = (8.0, 1.0);
    let config = LinkConfig {
        loss: Loss::Range { d50_m, width_m },
        ..LinkConfig::default()
    };
    // 20 000 packets per distance (5 senders × 4000 ticks, each distance on its own ticks so the
    // draws are independent of the other distances'); the count of losses must lie within 4.5
    // binomial standard deviations (a false alarm once in 150 000 runs per distance).
    let mut link = model(&config, 17, 0, 6);
    for (k, distance_m) in [6.0, 8.0, 10.0, 4.0].into_iter().enumerate() {
        let p = 1.0 / (1.0 + (-(distance_m - d50_m) / width_m).exp());
        assert_eq!(Loss::range_probability(distance_m, d50_m, width_m), p);
        let first = 4_000 * k as u64;
        let mut lost = 0u64;
        for sender in 1..6 {
            for tick in first..first + 4_000 {
                let admission = link.admit(sender, tick, distance_m).expect("known sender");
                if admission.original == Fate::Dropped {
                    lost += 1;
                }
            }
        }
        within_binomial(lost, 20_000, p, 4.5)
            .unwrap_or_else(|e| panic!("range loss at {distance_m} m: {e}"));
    }
    // The curve's fixed points: half at d50, 12 % and 88 % two widths either side, certain loss
    // far out and for a distance that is not a number.
    assert_eq!(Loss::range_probability(8.0, 8.0, 1.0), 0.5);
    assert!((Loss::range_probability(6.0, 8.0, 1.0) - 0.119_203).abs() < 1e-6);
    assert!((Loss::range_probability(10.0, 8.0, 1.0) - 0.880_797).abs() < 1e-6);
    assert_eq!(Loss::range_probability(1e6, 8.0, 1.0), 1.0);
    assert_eq!(Loss::range_probability(f64::NAN, 8.0, 1.0), 1.0);
    assert_eq!(Loss::range_probability(0.0, 1e3, 1.0), 0.0);
}

#[test]
fn duplicates_come_at_their_rate_never_before_the_original_and_only_of_packets_let_through() {
    let (p_loss, p_dup) = (0.3, 0.1);
    let config = LinkConfig {
        delay_s: 0.05,
        jitter: Jitter::Uniform { half_width_s: 0.03 },
        loss: Loss::Bernoulli { p: p_loss },
        duplicate_p: p_dup,
        ..LinkConfig::default()
    };
    let mut link = model(&config, 3, 0, 6);
    let (mut through, mut duplicated, mut later) = (0u64, 0u64, 0u64);
    for sender in 1..6 {
        for tick in 0..6_000 {
            match link.admit(sender, tick, 0.0).expect("known sender") {
                Admission {
                    original: Fate::Dropped,
                    duplicate,
                } => assert_eq!(duplicate, None, "a lost packet has no copy"),
                Admission {
                    original: Fate::DeliverAt(at),
                    duplicate,
                } => {
                    through += 1;
                    match duplicate {
                        None => {}
                        Some(Fate::DeliverAt(copy_at)) => {
                            duplicated += 1;
                            assert!(copy_at >= at, "copy at {copy_at} before its original {at}");
                            later += u64::from(copy_at > at);
                        }
                        Some(other) => panic!("no capacity is set, the copy was {other:?}"),
                    }
                }
                Admission { original, .. } => panic!("no capacity is set: {original:?}"),
            }
        }
    }
    // 30 000 packets, about 21 000 let through; duplicates ~ Binomial(let through, 0.1), within
    // 4.5 standard deviations (± 195).
    within_binomial(duplicated, through, p_dup, 4.5).unwrap_or_else(|e| panic!("duplicates: {e}"));
    within_binomial(30_000 - through, 30_000, p_loss, 4.5).unwrap_or_else(|e| panic!("loss: {e}"));
    // The copy's delay is its own draw: 2..8 ticks against the original's 2..8 ticks, later in
    // well over a third of the cases (a copy drawn earlier waits for the original).
    assert!(
        later * 3 > duplicated,
        "{later} of {duplicated} copies later than their original"
    );
}

/// A link with a delay of 5 ± 3 ticks (uniform jitter, so packets sent on consecutive ticks
/// bunch on one delivery tick) and a capacity, from senders 1..=3 to receiver 0.
fn bunching(capacity: u32) -> LinkConfig {
    LinkConfig {
        delay_s: 0.05,
        jitter: Jitter::Uniform { half_width_s: 0.03 },
        capacity_per_tick: Some(capacity),
        ..LinkConfig::default()
    }
}

#[test]
fn capacity_drops_exactly_the_copies_beyond_it_per_link_and_tick() {
    for capacity in [1, 2] {
        let config = bunching(capacity);
        // Offer order between senders varies from tick to tick; within a sender it is send order.
        let mut inbox = Inbox::new(model(&config, 9, 0, 4));
        let oracle = model(&config, 9, 0, 4);
        // Computed apart from the model: each packet's delivery tick from its delay draw, then
        // per (sender, delivery tick) every packet beyond the capacity is congested.
        let mut due = std::collections::BTreeMap::<(u32, u64), u64>::new();
        let mut released_per_link = std::collections::BTreeMap::<(u32, u64), u64>::new();
        for tick in 0..3_000u64 {
            let order: [u32; 3] = match tick % 3 {
                0 => [1, 2, 3],
                1 => [3, 1, 2],
                _ => [2, 3, 1],
            };
            for sender in order {
                let ticks = ((oracle.delay_s(sender, tick) / 0.01).round() as u64).max(1);
                *due.entry((sender, tick + ticks)).or_default() += 1;
                inbox
                    .offer(sender, tick, 0.0, (sender, tick))
                    .expect("known sender");
            }
            inbox.release(tick, |batch| {
                for d in batch {
                    *released_per_link.entry((d.sender, tick)).or_default() += 1;
                }
            });
        }
        inbox.release(u64::MAX, |_| ());
        let expected: u64 = due
            .values()
            .map(|&n| n.saturating_sub(capacity.into()))
            .sum();
        let counters = inbox.counters();
        assert_eq!(counters.congested, expected, "capacity {capacity}");
        // The jitter bunches enough for the test to mean something: the packets of one sender
        // due at a tick number 0 with probability 0.34 and 2 or more with 0.26, so about a
        // third of them are congested at capacity 1 (~3000) and 7 % at capacity 2 (~670).
        assert!(
            expected > 300,
            "capacity {capacity}: only {expected} congested"
        );
        assert!(
            released_per_link
                .values()
                .all(|&n| n <= u64::from(capacity)),
            "a link delivered more than {capacity} at a tick"
        );
        assert_eq!(counters.offered, 9_000);
        assert_eq!(counters.delivered + counters.congested, 9_000);
        assert_eq!(counters.in_flight, 0);
    }
}

#[test]
fn capacity_is_decided_per_link_whatever_the_other_senders_do() {
    // Sender 1's packets meet the same fates whether or not senders 2 and 3 send too.
    let config = bunching(1);
    let fates = |senders: &[u32]| {
        let mut link = model(&config, 9, 0, 4);
        let mut of_one = Vec::new();
        for tick in 0..500 {
            for &sender in senders {
                let admission = link.admit(sender, tick, 0.0).expect("known sender");
                if sender == 1 {
                    of_one.push(admission.original);
                }
            }
        }
        of_one
    };
    let alone = fates(&[1]);
    assert_eq!(alone, fates(&[3, 2, 1]));
    assert!(alone.contains(&Fate::Congested));
}

#[test]
fn counters_balance_at_every_tick_with_every_stage_on() {
    let config = LinkConfig {
        delay_s: 0.03,
        jitter: Jitter::Normal { std_s: 0.02 },
        loss: Loss::Range {
            d50_m: 5.0,
            width_m: 2.0,
        },
        duplicate_p: 0.2,
        capacity_per_tick: Some(1),
        ..LinkConfig::default()
    };
    let mut inbox = Inbox::new(model(&config, 5, 0, 5));
    for tick in 0..2_000u64 {
        for sender in 1..5u32 {
            let distance = f64::from(sender) * 2.0;
            inbox
                .offer(sender, tick, distance, ())
                .expect("known sender");
        }
        inbox.release(tick, |_| ());
        let c = inbox.counters();
        assert_eq!(
            c.offered + c.duplicated,
            c.dropped + c.congested + c.delivered + c.in_flight,
            "tick {tick}: {c:?}"
        );
    }
    let c = inbox.counters();
    assert!(
        c.dropped > 0 && c.duplicated > 0 && c.congested > 0,
        "{c:?}"
    );
}

/// Receiver `to`'s model among 4 robots with `overrides` on an ideal base link.
fn with_overrides(overrides: Vec<LinkOverride>, to: u32) -> LinkModel {
    let config = LinkConfig {
        overrides,
        ..LinkConfig::default()
    };
    model(&config, 1, to, 4)
}

/// Whether every one of 50 packets from `sender` is lost on `link`.
fn all_lost(link: &mut LinkModel, sender: u32) -> bool {
    (0..50).all(|tick| link.admit(sender, tick, 0.0).map(|a| a.original) == Ok(Fate::Dropped))
}

/// Whether none of 50 packets from `sender` is lost on `link`.
fn none_lost(link: &mut LinkModel, sender: u32) -> bool {
    (0..50).all(|tick| link.admit(sender, tick, 0.0).map(|a| a.original) != Ok(Fate::Dropped))
}

const DEAF: Option<Loss> = Some(Loss::Bernoulli { p: 1.0 });

#[test]
fn an_override_from_a_to_b_leaves_b_to_a_and_the_other_links_alone() {
    let lossy = || {
        vec![LinkOverride {
            from: Some(1),
            to: Some(2),
            loss: DEAF,
            delay_s: Some(0.1),
            ..LinkOverride::default()
        }]
    };
    let mut at_b = with_overrides(lossy(), 2);
    assert!(all_lost(&mut at_b, 1));
    assert!(none_lost(&mut at_b, 0) && none_lost(&mut at_b, 3));
    assert_eq!(at_b.params(1).delay_s, 0.1);
    assert_eq!(at_b.params(3).delay_s, 0.0);
    let mut at_a = with_overrides(lossy(), 1);
    assert!(none_lost(&mut at_a, 2));
    // `to` alone: every link into robot 2, none out of it.
    let into_b = || {
        vec![LinkOverride {
            to: Some(2),
            loss: DEAF,
            ..LinkOverride::default()
        }]
    };
    let mut at_b = with_overrides(into_b(), 2);
    assert!((0..4).filter(|&s| s != 2).all(|s| all_lost(&mut at_b, s)));
    assert!(none_lost(&mut with_overrides(into_b(), 0), 2));
}

#[test]
fn an_override_for_robots_selects_every_link_to_or_from_them() {
    let bad_radio = || {
        vec![LinkOverride {
            robots: Some(vec![3]),
            loss: DEAF,
            ..LinkOverride::default()
        }]
    };
    // Everything robot 3 hears is lost, and what it sends, but nothing between the others.
    let mut at_3 = with_overrides(bad_radio(), 3);
    assert!((0..3).all(|s| all_lost(&mut at_3, s)));
    for receiver in 0..3 {
        let mut link = with_overrides(bad_radio(), receiver);
        assert!(all_lost(&mut link, 3), "3 → {receiver}");
        let others = (0..3).filter(|&s| s != receiver).collect::<Vec<_>>();
        assert!(others.iter().all(|&s| none_lost(&mut link, s)));
    }
}

#[test]
fn later_overrides_win_field_by_field() {
    let config = LinkConfig {
        delay_s: 0.01,
        duplicate_p: 0.5,
        overrides: vec![
            LinkOverride {
                robots: Some(vec![1]),
                delay_s: Some(0.2),
                loss: DEAF,
                ..LinkOverride::default()
            },
            LinkOverride {
                from: Some(1),
                to: Some(2),
                delay_s: Some(0.05),
                capacity_per_tick: Some(3),
                ..LinkOverride::default()
            },
        ],
        ..LinkConfig::default()
    };
    let base = config.base();
    let one_to_two = LinkParams {
        delay_s: 0.05,                    // the second entry's
        loss: Loss::Bernoulli { p: 1.0 }, // the first entry's, which the second leaves alone
        capacity_per_tick: Some(3),       // the second entry's
        ..base                            // jitter and duplicates: [net.link]'s
    };
    assert_eq!(config.resolve(1, 2), one_to_two);
    let to_one = LinkParams {
        delay_s: 0.2,
        loss: Loss::Bernoulli { p: 1.0 },
        ..base
    };
    assert_eq!(config.resolve(2, 1), to_one);
    assert_eq!(config.resolve(1, 0), to_one);
    assert_eq!(config.resolve(0, 2), base);
    // The model resolves the same values once per sender.
    let at_two = model(&config, 1, 2, 4);
    assert_eq!(at_two.params(1), &one_to_two);
    assert_eq!(at_two.params(0), &base);
    assert_eq!(at_two.params(3), &base);
    let at_one = model(&config, 1, 1, 4);
    assert!(
        (0..4)
            .filter(|&s| s != 1)
            .all(|s| at_one.params(s) == &to_one)
    );
}

/// The message validating `config` for a team of 9 robots gives.
fn refusal(config: LinkConfig) -> String {
    match config.validate(9) {
        Ok(()) => panic!("accepted {config:?}"),
        Err(e) => e.to_string(),
    }
}

fn one_override(entry: LinkOverride) -> LinkConfig {
    LinkConfig {
        overrides: vec![
            LinkOverride {
                robots: Some(vec![0]),
                delay_s: Some(0.1),
                ..LinkOverride::default()
            },
            entry,
        ],
        ..LinkConfig::default()
    }
}

#[test]
fn refusals_name_the_field() {
    let range = |d50_m, width_m| LinkConfig {
        loss: Loss::Range { d50_m, width_m },
        ..LinkConfig::default()
    };
    assert_eq!(
        refusal(range(-1.0, 1.0)),
        "net.link.loss.d50_m: expected a finite number >= 0, got -1"
    );
    assert_eq!(
        refusal(range(8.0, 0.0)),
        "net.link.loss.width_m: expected a finite number > 0, got 0"
    );
    assert_eq!(
        refusal(range(8.0, f64::NAN)),
        "net.link.loss.width_m: expected a finite number > 0, got NaN"
    );
    assert_eq!(
        refusal(LinkConfig {
            duplicate_p: 1.5,
            ..LinkConfig::default()
        }),
        "net.link.duplicate_p: expected a probability in [0, 1], got 1.5"
    );
    assert_eq!(
        refusal(LinkConfig {
            capacity_per_tick: Some(0),
            ..LinkConfig::default()
        }),
        "net.link.capacity_per_tick: expected an integer >= 1, got 0"
    );
    let slow = |entry: LinkOverride| LinkOverride {
        delay_s: Some(0.1),
        ..entry
    };
    let cases = [
        (
            slow(LinkOverride {
                to: Some(12),
                ..LinkOverride::default()
            }),
            "net.link.overrides[1].to: robot 12 is not in the team of 9 robots",
        ),
        (
            slow(LinkOverride {
                from: Some(9),
                ..LinkOverride::default()
            }),
            "net.link.overrides[1].from: robot 9 is not in the team of 9 robots",
        ),
        (
            slow(LinkOverride {
                robots: Some(vec![1, 40]),
                ..LinkOverride::default()
            }),
            "net.link.overrides[1].robots[1]: robot 40 is not in the team of 9 robots",
        ),
        (
            slow(LinkOverride {
                robots: Some(vec![1]),
                to: Some(2),
                ..LinkOverride::default()
            }),
            "net.link.overrides[1].robots: expected either robots or from/to, not both",
        ),
        (
            slow(LinkOverride {
                robots: Some(vec![]),
                ..LinkOverride::default()
            }),
            "net.link.overrides[1].robots: expected at least one robot id: an empty list \
             selects no link",
        ),
        (
            slow(LinkOverride::default()),
            "net.link.overrides[1]: expected from, to or robots to select the links it \
             applies to",
        ),
        (
            slow(LinkOverride {
                from: Some(4),
                to: Some(4),
                ..LinkOverride::default()
            }),
            "net.link.overrides[1].to: selects no link: from and to name the same robot",
        ),
        (
            LinkOverride {
                from: Some(4),
                ..LinkOverride::default()
            },
            "net.link.overrides[1]: expected at least one of delay_s, jitter, loss, \
             duplicate_p, capacity_per_tick",
        ),
        (
            LinkOverride {
                from: Some(4),
                loss: Some(Loss::GilbertElliott {
                    p_good_to_bad: 0.1,
                    p_bad_to_good: 0.5,
                    loss_good: 0.0,
                    loss_bad: 2.0,
                }),
                ..LinkOverride::default()
            },
            "net.link.overrides[1].loss.loss_bad: expected a probability in [0, 1], got 2",
        ),
        (
            LinkOverride {
                from: Some(4),
                jitter: Some(Jitter::Normal { std_s: -1.0 }),
                ..LinkOverride::default()
            },
            "net.link.overrides[1].jitter.std_s: expected a finite number >= 0, got -1",
        ),
        (
            LinkOverride {
                from: Some(4),
                delay_s: Some(f64::INFINITY),
                ..LinkOverride::default()
            },
            "net.link.overrides[1].delay_s: expected a finite number >= 0, got inf",
        ),
        (
            LinkOverride {
                from: Some(4),
                duplicate_p: Some(-0.1),
                ..LinkOverride::default()
            },
            "net.link.overrides[1].duplicate_p: expected a probability in [0, 1], got -0.1",
        ),
        (
            LinkOverride {
                from: Some(4),
                capacity_per_tick: Some(0),
                ..LinkOverride::default()
            },
            "net.link.overrides[1].capacity_per_tick: expected an integer >= 1, got 0",
        ),
    ];
    for (entry, message) in cases {
        assert_eq!(refusal(one_override(entry)), message);
    }
    // The model refuses the same, for its own team size.
    let far = one_override(LinkOverride {
        to: Some(5),
        delay_s: Some(0.1),
        ..LinkOverride::default()
    });
    assert!(far.validate(9).is_ok());
    let e = LinkModel::new(far, 1, 0.01, 0, 4).map(|_| ());
    assert_eq!(
        e.map_err(|e| e.to_string()),
        Err("net.link.overrides[1].to: robot 5 is not in the team of 4 robots".to_owned())
    );
}

#[test]
fn toml_reads_range_loss_duplicates_capacity_and_overrides() {
    let parsed: LinkConfig = toml::from_str(
        "loss = { kind = \"range\", d50_m = 8.0, width_m = 1.0 }\n\
         duplicate_p = 0.05\n\
         capacity_per_tick = 2\n\
         [[overrides]]\nfrom = 3\nto = 4\nloss = { kind = \"bernoulli\", p = 0.5 }\n\
         [[overrides]]\nrobots = [1, 2]\ndelay_s = 0.2\ncapacity_per_tick = 1\n",
    )
    .expect("a valid link section");
    assert_eq!(
        parsed,
        LinkConfig {
            loss: Loss::Range {
                d50_m: 8.0,
                width_m: 1.0
            },
            duplicate_p: 0.05,
            capacity_per_tick: Some(2),
            overrides: vec![
                LinkOverride {
                    from: Some(3),
                    to: Some(4),
                    loss: Some(Loss::Bernoulli { p: 0.5 }),
                    ..LinkOverride::default()
                },
                LinkOverride {
                    robots: Some(vec![1, 2]),
                    delay_s: Some(0.2),
                    capacity_per_tick: Some(1),
                    ..LinkOverride::default()
                },
            ],
            ..LinkConfig::default()
        }
    );
    for bad in [
        "loss = { kind = \"range\", d50_m = 8.0 }",
        "loss = { kind = \"range\", d50_m = 8.0, width_m = 1.0, p = 0.1 }",
        "capacity_per_tick = -1",
        "capacity_per_tick = 1.5",
        "[[overrides]]\nfrom = 1\nbogus = 2",
        "[[overrides]]\nfrom = -1\ndelay_s = 0.1",
    ] {
        assert!(
            toml::from_str::<LinkConfig>(bad).is_err(),
            "accepted {bad:?}"
        );
    }
}
