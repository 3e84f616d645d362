//! The link model delivers what its configuration promises: loss rates, burst lengths, delays in
//! ticks and jitter spread, deterministically per seed and independent of arrival order.

use broker_free_net::link::{
    Delivered, Fate, Inbox, Jitter, LinkConfig, LinkCounters, LinkModel, Loss, UnknownSender,
};

/// A model for `receiver` among `n` robots; the configurations used here are valid.
fn model(config: LinkConfig, seed: u64, dt_s: f64, receiver: u32, n: usize) -> LinkModel {
    LinkModel::new(config, seed, dt_s, receiver, n).expect("valid link configuration")
}

/// The original's fate of the packet `sender` stamped at `tick` (at distance 0, which only a
/// range-dependent loss reads).
fn fate(link: &mut LinkModel, sender: u32, tick: u64) -> Result<Fate, UnknownSender> {
    link.admit(sender, tick, 0.0).map(|a| a.original)
}

fn with_loss(loss: Loss) -> LinkConfig {
    LinkConfig {
        loss,
        ..LinkConfig::default()
    }
}

fn with_delay(delay_s: f64, jitter: Jitter) -> LinkConfig {
    LinkConfig {
        delay_s,
        jitter,
        ..LinkConfig::default()
    }
}

/// A local splitmix64 stream, for shuffling in tests.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            items.swap(i, (self.next() % (i as u64 + 1)) as usize);
        }
    }
}

/// Mean and population standard deviation.
fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[test]
fn bernoulli_loss_rate_is_inside_the_99_percent_binomial_interval() {
    let p = 0.2;
    let (senders, ticks) = (5u32, 4_000u64);
    let mut drops = 0u64;
    // Two receivers so the packets travel over ten directed links.
    for receiver in [5, 6] {
        let mut link = model(with_loss(Loss::Bernoulli { p }), 11, 0.01, receiver, 7);
        for sender in 0..senders {
            for tick in 0..ticks {
                if fate(&mut link, sender, tick) == Ok(Fate::Dropped) {
                    drops += 1;
                }
            }
        }
    }
    let n = (2 * u64::from(senders) * ticks) as f64;
    // Drops ~ Binomial(n, p); normal approximation with z = 2.576 for a two-sided 99 % interval
    // (n p = 8000 >> 1, so the approximation is accurate).
    let half_width = 2.576 * (n * p * (1.0 - p)).sqrt();
    let expected = n * p;
    assert!(
        (drops as f64 - expected).abs() <= half_width,
        "{drops} drops of {n}, expected {expected} ± {half_width}"
    );
}

#[test]
fn gilbert_elliott_mean_burst_length_matches_theory() {
    let (p_gb, p_bg) = (0.05, 0.25);
    let loss = Loss::GilbertElliott {
        p_good_to_bad: p_gb,
        p_bad_to_good: p_bg,
        loss_good: 0.0,
        loss_bad: 1.0,
    };
    let (senders, ticks) = (4u32, 20_000u64);
    let mut link = model(with_loss(loss), 5, 0.01, 9, 10);
    let (mut dropped, mut bursts, mut burst_packets) = (0u64, 0u64, 0u64);
    for sender in 0..senders {
        let mut run = 0u64;
        for tick in 0..ticks {
            match fate(&mut link, sender, tick) {
                Ok(Fate::Dropped) => run += 1,
                Ok(Fate::DeliverAt(_)) if run > 0 => {
                    // Only completed bursts (followed by a delivery) are counted.
                    bursts += 1;
                    burst_packets += run;
                    dropped += run;
                    run = 0;
                }
                Ok(Fate::DeliverAt(_)) => {}
                other => panic!("no capacity is set: {other:?}"),
            }
        }
        dropped += run;
    }
    let n = f64::from(senders) * ticks as f64;

    // Bursts are sojourns in the bad state: geometric with mean 1 / p_bg and standard deviation
    // sqrt(1 - p_bg) / p_bg. Tolerance: 4 standard errors of the mean over the observed bursts.
    let mean_burst = burst_packets as f64 / bursts as f64;
    let burst_tolerance = 4.0 * (1.0 - p_bg).sqrt() / p_bg / (bursts as f64).sqrt();
    assert!(
        (mean_burst - 1.0 / p_bg).abs() <= burst_tolerance,
        "mean burst {mean_burst} over {bursts} bursts, expected {} ± {burst_tolerance}",
        1.0 / p_bg
    );

    // Long-run loss = stationary bad probability π = p_gb / (p_gb + p_bg). The chain's lag-1
    // correlation is λ = 1 - p_gb - p_bg, so the fraction's variance is π(1-π)(1+λ)/((1-λ) n);
    // tolerance 4 of its standard deviations (starting in the good state biases it by about
    // π / ((1-λ) × packets per link) = 3e-5, far less).
    let pi = p_gb / (p_gb + p_bg);
    let lambda = 1.0 - p_gb - p_bg;
    let loss_tolerance = 4.0 * (pi * (1.0 - pi) * (1.0 + lambda) / ((1.0 - lambda) * n)).sqrt();
    let rate = dropped as f64 / n;
    assert!(
        (rate - pi).abs() <= loss_tolerance,
        "loss rate {rate}, expected {pi} ± {loss_tolerance}"
    );
}

#[test]
fn constant_delay_is_exact_in_ticks() {
    let cases = [
        (0.5, 50),  // 0.5 s at dt 0.01 s
        (0.0, 1),   // no delay still takes the one-tick minimum
        (0.004, 1), // rounds to 0 ticks, then the minimum
        (0.006, 1), // rounds to 1 tick
        (0.123, 12),
    ];
    for (delay_s, ticks) in cases {
        let mut link = model(with_delay(delay_s, Jitter::None {}), 3, 0.01, 0, 4);
        for sender in 0..4 {
            for sent in [0, 7, 1_000_000] {
                assert_eq!(
                    fate(&mut link, sender, sent),
                    Ok(Fate::DeliverAt(sent + ticks)),
                    "delay {delay_s} s, sender {sender}, sent at {sent}"
                );
                assert_eq!(link.delay_s(sender, sent), delay_s);
            }
        }
    }
}

/// Delays (s) of 4 senders × 5000 ticks, after checking that each admission's delivery tick is
/// sent + max(1, round(delay / dt)).
fn sampled_delays(config: LinkConfig, dt_s: f64) -> Vec<f64> {
    let mut link = model(config, 21, dt_s, 2, 4);
    let mut delays = Vec::new();
    for sender in 0..4 {
        for sent in 0..5_000 {
            let delay = link.delay_s(sender, sent);
            let ticks = ((delay / dt_s).round() as u64).max(1);
            assert_eq!(
                fate(&mut link, sender, sent),
                Ok(Fate::DeliverAt(sent + ticks))
            );
            delays.push(delay);
        }
    }
    delays
}

#[test]
fn jitter_stays_in_bounds_and_has_the_configured_spread() {
    // Uniform: delay 0.5 ± 0.1 s, standard deviation h / sqrt(3) = 0.0577 s. For 20000 draws the
    // mean's standard error is 4.1e-4 s (bound 5 of them: 2e-3); the sample std's relative standard
    // error is sqrt((kurtosis - 1) / 4n) = sqrt(0.8 / 80000) = 0.32 % (bound 2 %).
    let half_width_s = 0.1;
    let delays = sampled_delays(with_delay(0.5, Jitter::Uniform { half_width_s }), 0.001);
    assert!(delays.iter().all(|d| (0.4..=0.6).contains(d)));
    let (mean, std) = mean_std(&delays);
    let expected_std = half_width_s / 3f64.sqrt();
    assert!((mean - 0.5).abs() < 2e-3, "uniform mean {mean}");
    assert!((std / expected_std - 1.0).abs() < 0.02, "uniform std {std}");

    // Normal: delay 0.5 s, std 0.02 s (clamping at 0 is 25 std away). Mean standard error 1.4e-4 s
    // (bound 1e-3); relative standard error of the sample std sqrt(2 / 4n) = 0.5 % (bound 3 %).
    // Each draw is a Box–Muller value, bounded by 8.6 standard deviations.
    let std_s = 0.02;
    let delays = sampled_delays(with_delay(0.5, Jitter::Normal { std_s }), 0.001);
    assert!(delays.iter().all(|d| (d - 0.5).abs() < 8.6 * std_s));
    let (mean, std) = mean_std(&delays);
    assert!((mean - 0.5).abs() < 1e-3, "normal mean {mean}");
    assert!((std / std_s - 1.0).abs() < 0.03, "normal std {std}");
}

#[test]
fn negative_total_delay_is_clamped_to_zero_and_takes_one_tick() {
    // Delay 0 with N(0, 0.05²) jitter: about half the draws are negative and must become 0.
    let delays = sampled_delays(with_delay(0.0, Jitter::Normal { std_s: 0.05 }), 0.01);
    assert!(delays.iter().all(|&d| d >= 0.0));
    let zeros = delays.iter().filter(|&&d| d == 0.0).count() as f64 / delays.len() as f64;
    // P(N < 0) = 1/2; standard error sqrt(1/4 / 20000) = 0.35 %, bound 2 %.
    assert!((zeros - 0.5).abs() < 0.02, "fraction clamped {zeros}");
}

/// The messages released at one tick: (release tick, messages with payload (sender, sent tick)).
type Batch = (u64, Vec<Delivered<(u32, u64)>>);

/// What one receiver sees, tick by tick, when at each tick the packets stamped then arrive in an
/// order given by `shuffle_seed`.
fn run_inbox(shuffle_seed: u64) -> Vec<Batch> {
    let config = LinkConfig {
        delay_s: 0.05,
        jitter: Jitter::Uniform { half_width_s: 0.04 },
        loss: Loss::GilbertElliott {
            p_good_to_bad: 0.1,
            p_bad_to_good: 0.5,
            loss_good: 0.05,
            loss_bad: 0.9,
        },
        ..LinkConfig::default()
    };
    let mut inbox = Inbox::new(model(config, 8, 0.01, 0, 8));
    let mut order = SplitMix(shuffle_seed);
    let mut senders: Vec<u32> = (1..8).collect();
    let mut seen = Vec::new();
    for tick in 0..80 {
        if tick < 60 {
            order.shuffle(&mut senders);
            for &sender in &senders {
                inbox
                    .offer(sender, tick, 0.0, (sender, tick))
                    .expect("known sender");
            }
        }
        seen.push((tick, inbox.release(tick, <[_]>::to_vec)));
    }
    let counters = inbox.counters();
    assert_eq!(counters.offered, 7 * 60);
    assert_eq!(counters.offered, counters.delivered + counters.dropped);
    seen
}

#[test]
fn release_order_does_not_depend_on_offer_order() {
    let a = run_inbox(1);
    let b = run_inbox(2);
    assert_eq!(a, b);
    for (tick, batch) in &a {
        assert!(
            batch
                .windows(2)
                .all(|w| (w[0].sender, w[0].sent_tick) < (w[1].sender, w[1].sent_tick)),
            "batch of tick {tick} not sorted by (sender, sent tick)"
        );
        assert!(batch.iter().all(|d| d.payload == (d.sender, d.sent_tick)));
        assert!(batch.iter().all(|d| d.sent_tick < *tick));
    }
    // Jitter of 1..9 ticks interleaves sent ticks within a batch, so the sort had work to do.
    assert!(
        a.iter()
            .any(|(_, batch)| { batch.windows(2).any(|w| w[0].sent_tick != w[1].sent_tick) })
    );
}

/// The payloads of a release, in order.
fn payloads<T: Copy>(due: &[Delivered<T>]) -> Vec<T> {
    due.iter().map(|d| d.payload).collect()
}

#[test]
fn messages_of_one_sender_with_the_same_tick_keep_their_offer_order() {
    let mut inbox = Inbox::new(model(with_delay(0.02, Jitter::None {}), 1, 0.01, 0, 3));
    for payload in ["first", "second"] {
        inbox.offer(2, 5, 0.0, payload).expect("known sender");
    }
    inbox.offer(1, 5, 0.0, "other").expect("known sender");
    assert!(
        inbox.release(6, <[_]>::is_empty),
        "0.02 s at dt 0.01 s is two ticks"
    );
    let payloads = inbox.release(7, payloads);
    assert_eq!(payloads, ["other", "first", "second"]);
}

#[test]
fn offer_order_holds_between_a_message_waiting_beyond_the_calendar_and_a_later_one() {
    // 2.56 s at dt 0.01 s is 256 ticks, just beyond the inbox's calendar when offered at once;
    // the same (sender, sent tick) offered again ten ticks later falls inside it.
    let mut inbox = Inbox::new(model(with_delay(2.56, Jitter::None {}), 1, 0.01, 0, 3));
    inbox.offer(2, 5, 0.0, "first").expect("known sender");
    assert!(inbox.release(10, <[_]>::is_empty));
    inbox.offer(2, 5, 0.0, "second").expect("known sender");
    inbox.offer(1, 5, 0.0, "other").expect("known sender");
    assert!(inbox.release(260, <[_]>::is_empty));
    let payloads = inbox.release(261, payloads);
    assert_eq!(payloads, ["other", "first", "second"]);
}

/// Drop decisions of receiver 3 over 5 senders × 2000 ticks with 30 % Bernoulli loss.
fn drops(seed: u64) -> Vec<bool> {
    let mut link = model(with_loss(Loss::Bernoulli { p: 0.3 }), seed, 0.01, 3, 6);
    (0..5)
        .flat_map(|sender| (0..2_000).map(move |tick| (sender, tick)))
        .map(|(sender, tick)| fate(&mut link, sender, tick) == Ok(Fate::Dropped))
        .collect()
}

#[test]
fn same_seed_same_drops_other_seed_other_drops() {
    assert_eq!(drops(77), drops(77));
    // Independent draws disagree with probability 2 p (1 - p) = 0.42; over 10000 packets the
    // standard error is 0.5 %, so a fraction below 0.35 would mean the seed barely matters.
    let (a, b) = (drops(77), drops(78));
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count() as f64 / a.len() as f64;
    assert!(
        differ > 0.35,
        "only {differ} of decisions changed with the seed"
    );
}

#[test]
fn out_of_range_sender_is_rejected_not_panicking() {
    let burst = Loss::GilbertElliott {
        p_good_to_bad: 0.1,
        p_bad_to_good: 0.1,
        loss_good: 0.0,
        loss_bad: 1.0,
    };
    for loss in [Loss::None {}, burst] {
        let mut link = model(with_loss(loss), 1, 0.01, 0, 4);
        for sender in [4, u32::MAX] {
            assert_eq!(
                fate(&mut link, sender, 0),
                Err(UnknownSender {
                    sender,
                    n_robots: 4
                })
            );
        }
        let mut inbox = Inbox::new(model(with_loss(loss), 1, 0.01, 0, 4));
        assert!(inbox.offer(4, 0, 0.0, ()).is_err());
        assert_eq!(inbox.counters(), LinkCounters::default());
        assert!(inbox.offer(3, 0, 0.0, ()).is_ok());
        assert_eq!(inbox.counters().offered, 1);
    }
}

#[test]
fn counters_add_up_over_receivers() {
    let config = with_loss(Loss::Bernoulli { p: 0.5 });
    let mut total = LinkCounters::default();
    let mut out = Vec::new();
    for receiver in 0..3 {
        let mut inbox = Inbox::new(model(config.clone(), 4, 0.01, receiver, 3));
        for tick in 0..100 {
            for sender in 0..3 {
                inbox.offer(sender, tick, 0.0, ()).expect("known sender");
            }
        }
        inbox.release(101, |due| out.extend_from_slice(due));
        let c = inbox.counters();
        assert_eq!((c.offered, c.delivered + c.dropped), (300, 300));
        total.add(c);
    }
    assert_eq!(total.offered, 900);
    assert_eq!(total.delivered as usize, out.len());
    assert_eq!(total.delivered + total.dropped, 900);
}

#[test]
fn config_validation_errors_name_the_field() {
    let message = |config: LinkConfig| config.validate(4).map_err(|e| e.to_string());
    assert_eq!(
        message(with_loss(Loss::Bernoulli { p: 1.5 })),
        Err("net.link.loss.p: expected a probability in [0, 1], got 1.5".to_owned())
    );
    assert_eq!(
        message(with_delay(f64::NAN, Jitter::None {})),
        Err("net.link.delay_s: expected a finite number >= 0, got NaN".to_owned())
    );
    assert_eq!(
        message(with_delay(
            0.1,
            Jitter::Normal {
                std_s: f64::INFINITY
            }
        )),
        Err("net.link.jitter.std_s: expected a finite number >= 0, got inf".to_owned())
    );
    assert_eq!(
        message(with_delay(
            0.1,
            Jitter::Uniform {
                half_width_s: -0.01
            }
        )),
        Err("net.link.jitter.half_width_s: expected a finite number >= 0, got -0.01".to_owned())
    );
    let burst = Loss::GilbertElliott {
        p_good_to_bad: 0.1,
        p_bad_to_good: -0.2,
        loss_good: 0.0,
        loss_bad: 1.0,
    };
    assert_eq!(
        message(with_loss(burst)),
        Err("net.link.loss.p_bad_to_good: expected a probability in [0, 1], got -0.2".to_owned())
    );
    assert_eq!(message(LinkConfig::default()), Ok(()));

    let bad_tick = LinkModel::new(LinkConfig::default(), 0, 0.0, 0, 2).map(|_| ());
    assert_eq!(
        bad_tick.map_err(|e| e.to_string()),
        Err("dt_s: expected a finite number > 0, got 0".to_owned())
    );
    assert!(LinkModel::new(with_loss(Loss::Bernoulli { p: 2.0 }), 0, 0.01, 0, 2).is_err());
}

#[test]
fn toml_parsing_fills_defaults_and_rejects_unknown_fields() {
    let parsed: LinkConfig = toml::from_str(
        "delay_s = 0.05\n\
         jitter = { kind = \"normal\", std_s = 0.01 }\n\
         loss = { kind = \"gilbert_elliott\", p_good_to_bad = 0.01, p_bad_to_good = 0.3 }",
    )
    .expect("valid link section");
    assert_eq!(
        parsed,
        LinkConfig {
            delay_s: 0.05,
            jitter: Jitter::Normal { std_s: 0.01 },
            loss: Loss::GilbertElliott {
                p_good_to_bad: 0.01,
                p_bad_to_good: 0.3,
                loss_good: 0.0,
                loss_bad: 1.0,
            },
            ..LinkConfig::default()
        }
    );
    assert_eq!(toml::from_str::<LinkConfig>(""), Ok(LinkConfig::default()));
    for bad in [
        "delay_s = 0.1\nbogus = 1",
        "loss = { kind = \"bernoulli\", p = 0.1, q = 2 }",
        "loss = { kind = \"sometimes\" }",
        "jitter = { kind = \"uniform\" }",
        "loss = { kind = \"none\", p = 0.2 }",
        "jitter = { kind = \"none\", std_s = 0.2 }",
    ] {
        assert!(
            toml::from_str::<LinkConfig>(bad).is_err(),
            "accepted {bad:?}"
        );
    }
}

/// Every message leaves at the first release at or after its delivery tick, sorted by (sender,
/// sent tick), for delays either side of how far the inbox books ahead in O(1) (256 ticks) and
/// for a receiver that releases only every few ticks.
#[test]
fn messages_leave_at_their_delivery_tick_for_short_and_long_delays() {
    // 2.56 s ± 0.3 s at dt 0.01 s: 226..286 ticks; and 0.02 s ± 0.01 s: 1..3 ticks.
    for (delay_s, half_width_s) in [(2.56, 0.3), (0.02, 0.01)] {
        for every in [1, 7] {
            let config = with_delay(delay_s, Jitter::Uniform { half_width_s });
            let mut inbox = Inbox::new(model(config.clone(), 5, 0.01, 0, 6));
            let mut oracle = model(config, 5, 0.01, 0, 6);
            let mut expected = Vec::new();
            let mut got = Vec::new();
            let mut last_release = None;
            for tick in 0..400u64 {
                if tick < 40 {
                    for sender in (1..6).rev() {
                        let Ok(Fate::DeliverAt(at)) = fate(&mut oracle, sender, tick) else {
                            panic!("no loss configured");
                        };
                        expected.push((at, sender, tick));
                        inbox
                            .offer(sender, tick, 0.0, (sender, tick))
                            .expect("known sender");
                    }
                }
                if tick % every == 0 {
                    let keys: Vec<(u32, u64)> = inbox.release(tick, |due| {
                        due.iter().map(|d| (d.sender, d.sent_tick)).collect()
                    });
                    let mut sorted = keys.clone();
                    sorted.sort();
                    assert_eq!(
                        keys, sorted,
                        "tick {tick}: released in (sender, sent) order"
                    );
                    got.extend(keys.into_iter().map(|(s, t)| (tick, s, t)));
                    for &(at, s, t) in expected
                        .iter()
                        .filter(|e| e.0 <= tick && last_release.is_none_or(|last| e.0 > last))
                    {
                        assert!(
                            got.contains(&(tick, s, t)),
                            "({s}, {t}) due at {at}, released at {tick}?"
                        );
                    }
                    last_release = Some(tick);
                }
            }
            assert_eq!(
                got.len(),
                expected.len(),
                "delay {delay_s} s, release every {every}"
            );
        }
    }
}
