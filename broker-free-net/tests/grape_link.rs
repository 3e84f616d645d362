//! GRAPE's messages on links of their own (`[net.link.grape]`): the table parses and is checked
//! field by field, each GRAPE link layers the state link's values, the table's and its
//! overrides', and a model of each kind draws with keys of its own, the packets' exactly as
//! they always were.

use broker_free_net::link::{
    Admission, Fate, GRAPE_PURPOSE_OFFSET, GrapeLinkConfig, Jitter, LinkConfig, LinkKind,
    LinkModel, LinkOverride, LinkParams, Loss,
};
use broker_free_net::seeded::{Purpose, unit};

/// A `[net.link]` section with a `[net.link.grape]` table, as a scenario writes them.
const LAYERED: &str = r#"
delay_s = 1.0
loss = { kind = "bernoulli", p = 0.1 }

[[overrides]]
robots = [4]
delay_s = 2.0
loss = { kind = "bernoulli", p = 0.5 }

[grape]
delay_s = 0.0
duplicate_p = 0.2

[[grape.overrides]]
from = 4
to = 2
loss = { kind = "none" }

[[grape.overrides]]
from = 5
capacity_per_tick = 3
"#;

fn layered() -> LinkConfig {
    toml::from_str(LAYERED).expect("a valid link section")
}

/// A model of `kind` for `receiver` among `n` robots; the configurations here are valid.
fn model(kind: LinkKind, config: &LinkConfig, receiver: u32, n: usize) -> LinkModel {
    LinkModel::for_kind(kind, config.clone(), 7, 0.01, receiver, n).expect("a valid link")
}

#[test]
fn the_grape_table_parses_into_its_fields_and_overrides_and_is_left_out_when_absent() {
    let config = layered();
    let grape = config.grape.as_ref().expect("[net.link.grape] is read");
    assert_eq!(grape.delay_s, Some(0.0));
    assert_eq!(grape.duplicate_p, Some(0.2));
    assert_eq!(
        (grape.jitter, grape.loss, grape.capacity_per_tick),
        (None, None, None)
    );
    assert_eq!(
        grape.overrides,
        [
            LinkOverride {
                from: Some(4),
                to: Some(2),
                loss: Some(Loss::None {}),
                ..LinkOverride::default()
            },
            LinkOverride {
                from: Some(5),
                capacity_per_tick: Some(3),
                ..LinkOverride::default()
            },
        ]
    );
    // What a scenario wrote comes back from what a robot's process is handed.
    let json = serde_json::to_string(&config).expect("serializable");
    assert_eq!(serde_json::from_str::<LinkConfig>(&json).ok(), Some(config));
    // Without the table nothing of it is written, so a scenario without it is as it was.
    let plain = serde_json::to_string(&LinkConfig::default()).expect("serializable");
    assert!(!plain.contains("grape"), "{plain}");
    assert_eq!(toml::from_str::<LinkConfig>("").map(|c| c.grape), Ok(None));
    for bad in [
        "[grape]\ndelay = 0.1",
        "[grape]\nfrom = 2",
        "[grape]\nloss = { kind = \"bernoulli\", p = 0.1, q = 2 }",
        "[[grape.overrides]]\nto = 1\nbogus = 1",
    ] {
        assert!(
            toml::from_str::<LinkConfig>(bad).is_err(),
            "accepted {bad:?}"
        );
    }
}

#[test]
fn a_grape_link_has_the_state_links_values_then_the_grape_tables_then_its_overrides() {
    let config = layered();
    let state = |delay_s, p| LinkParams {
        delay_s,
        jitter: Jitter::None {},
        loss: Loss::Bernoulli { p },
        duplicate_p: 0.0,
        capacity_per_tick: None,
    };
    let grape = |from, to| config.resolve_for(LinkKind::Grape, from, to);
    // The states: [net.link] and its overrides, as ever.
    assert_eq!(config.resolve(1, 2), state(1.0, 0.1));
    assert_eq!(config.resolve(4, 2), state(2.0, 0.5));
    assert_eq!(config.resolve_for(LinkKind::Packet, 4, 2), state(2.0, 0.5));
    // GRAPE on a link no override selects: the table's fields on [net.link]'s.
    let undelayed = LinkParams {
        delay_s: 0.0,
        duplicate_p: 0.2,
        ..state(1.0, 0.1)
    };
    assert_eq!(grape(1, 2), undelayed);
    // The bad radio at robot 4 (a state override) reaches GRAPE too; the table's delay wins.
    let bad_radio = LinkParams {
        loss: Loss::Bernoulli { p: 0.5 },
        ..undelayed
    };
    assert_eq!(grape(4, 3), bad_radio);
    assert_eq!(grape(3, 4), bad_radio);
    // A GRAPE override wins over both, on the links it selects alone.
    let mended = LinkParams {
        loss: Loss::None {},
        ..bad_radio
    };
    assert_eq!(grape(4, 2), mended);
    let capped = LinkParams {
        capacity_per_tick: Some(3),
        ..undelayed
    };
    assert_eq!(grape(5, 1), capped);
    assert_eq!(config.resolve(5, 1), state(1.0, 0.1));
    assert_eq!(config.named_robots(), [2, 4, 5]);
    assert_eq!(config.grape_kind(), LinkKind::Grape);
    // Each model finds its kind's values, for senders only a GRAPE override names too.
    for kind in [LinkKind::Packet, LinkKind::Grape] {
        let link = model(kind, &config, 2, 8);
        for sender in [0, 1, 3, 4, 5, 6, 7] {
            let expected = config.resolve_for(kind, sender, 2);
            assert_eq!(*link.params(sender), expected, "{kind:?} from {sender}");
        }
    }
    // Without the table, GRAPE's links would be the states'.
    let plain = LinkConfig {
        grape: None,
        ..config.clone()
    };
    assert_eq!(plain.grape_kind(), LinkKind::Packet);
    for (from, to) in [(1, 2), (4, 2), (5, 1)] {
        assert_eq!(
            plain.resolve_for(LinkKind::Grape, from, to),
            plain.resolve(from, to)
        );
    }
}

#[test]
fn grape_table_errors_name_their_field_path() {
    let with_grape = |grape: GrapeLinkConfig| LinkConfig {
        grape: Some(grape),
        ..LinkConfig::default()
    };
    let message = |grape: GrapeLinkConfig| with_grape(grape).validate(9).map_err(|e| e.to_string());
    assert_eq!(
        message(GrapeLinkConfig {
            delay_s: Some(-1.0),
            ..GrapeLinkConfig::default()
        }),
        Err("net.link.grape.delay_s: expected a finite number >= 0, got -1".to_owned())
    );
    assert_eq!(
        message(GrapeLinkConfig {
            jitter: Some(Jitter::Uniform {
                half_width_s: f64::NAN
            }),
            ..GrapeLinkConfig::default()
        }),
        Err(
            "net.link.grape.jitter.half_width_s: expected a finite number >= 0, got NaN".to_owned()
        )
    );
    assert_eq!(
        message(GrapeLinkConfig {
            loss: Some(Loss::Bernoulli { p: 1.5 }),
            ..GrapeLinkConfig::default()
        }),
        Err("net.link.grape.loss.p: expected a probability in [0, 1], got 1.5".to_owned())
    );
    assert_eq!(
        message(GrapeLinkConfig {
            capacity_per_tick: Some(0),
            ..GrapeLinkConfig::default()
        }),
        Err("net.link.grape.capacity_per_tick: expected an integer >= 1, got 0".to_owned())
    );
    let override_of = |entry: LinkOverride| GrapeLinkConfig {
        overrides: vec![entry],
        ..GrapeLinkConfig::default()
    };
    assert_eq!(
        message(override_of(LinkOverride {
            to: Some(12),
            delay_s: Some(0.1),
            ..LinkOverride::default()
        })),
        Err("net.link.grape.overrides[0].to: robot 12 is not in the team of 9 robots".to_owned())
    );
    assert_eq!(
        message(override_of(LinkOverride {
            from: Some(2),
            ..LinkOverride::default()
        })),
        Err(
            "net.link.grape.overrides[0]: expected at least one of delay_s, jitter, loss, \
             duplicate_p, capacity_per_tick"
                .to_owned()
        )
    );
    // An empty table would change nothing: refused, saying so.
    let empty = message(GrapeLinkConfig::default()).expect_err("an empty table");
    assert!(
        empty.starts_with("net.link.grape: expected at least one of delay_s")
            && empty.contains("an empty table changes nothing"),
        "{empty}"
    );
    assert_eq!(
        message(override_of(LinkOverride {
            robots: Some(vec![8]),
            loss: Some(Loss::None {}),
            ..LinkOverride::default()
        })),
        Ok(())
    );
    // A model of either kind refuses what validation refuses.
    let bad = with_grape(GrapeLinkConfig {
        delay_s: Some(-1.0),
        ..GrapeLinkConfig::default()
    });
    for kind in [LinkKind::Packet, LinkKind::Grape] {
        assert!(LinkModel::for_kind(kind, bad.clone(), 1, 0.01, 0, 9).is_err());
    }
}

/// Loss, jitter and duplicates at once, on every link.
fn impaired() -> LinkConfig {
    LinkConfig {
        delay_s: 0.05,
        jitter: Jitter::Uniform { half_width_s: 0.04 },
        loss: Loss::Bernoulli { p: 0.3 },
        duplicate_p: 0.25,
        ..LinkConfig::default()
    }
}

/// The admission the impaired link gives the packet `sender` stamped `tick` to `receiver` in a
/// run of seed 7 at dt = 0.01 s, worked out from the draws themselves, each keyed by (seed,
/// purpose + `offset`, sender, receiver, tick).
fn expected(offset: u64, sender: u32, receiver: u32, tick: u64) -> Admission {
    let draw = |purpose: Purpose| {
        let key = purpose.key() + offset;
        unit(&[7, key, u64::from(sender), u64::from(receiver), tick])
    };
    if draw(Purpose::Loss) < 0.3 {
        return Admission {
            original: Fate::Dropped,
            duplicate: None,
        };
    }
    let due = |purpose| {
        let delay: f64 = (0.05 + 0.04 * (2.0 * draw(purpose) - 1.0)).max(0.0);
        tick + ((delay / 0.01).round() as u64).max(1)
    };
    let at = due(Purpose::Jitter);
    Admission {
        original: Fate::DeliverAt(at),
        duplicate: (draw(Purpose::Duplicate) < 0.25)
            .then(|| Fate::DeliverAt(due(Purpose::DuplicateJitter).max(at))),
    }
}

/// What a model of `kind` built from `config` for receiver 2 of 5 does to 400 ticks of packets
/// from robots 0, 1, 3 and 4.
fn fates(kind: LinkKind, config: &LinkConfig) -> Vec<Admission> {
    let mut link = model(kind, config, 2, 5);
    let packets = (0..400u64).flat_map(|tick| [0, 1, 3, 4].map(|sender| (sender, tick)));
    packets
        .map(|(sender, tick)| link.admit(sender, tick, 0.0).expect("a robot of the run"))
        .collect()
}

/// [`expected`] for the packets [`fates`] offers.
fn expected_fates(offset: u64) -> Vec<Admission> {
    let packets = (0..400u64).flat_map(|tick| [0, 1, 3, 4].map(|sender| (sender, tick)));
    packets
        .map(|(sender, tick)| expected(offset, sender, 2, tick))
        .collect()
}

#[test]
fn the_packet_kinds_draws_are_keyed_as_they_always_were_with_or_without_the_grape_table() {
    let plain = impaired();
    let packets = fates(LinkKind::Packet, &plain);
    assert_eq!(packets, expected_fates(0));
    // LinkModel::new is the packets' model, and a [net.link.grape] table leaves it alone.
    let mut old = model(LinkKind::Packet, &plain, 2, 5);
    let mut new = LinkModel::new(plain.clone(), 7, 0.01, 2, 5).expect("a valid link");
    for tick in 0..400 {
        assert_eq!(
            old.admit(3, tick, 0.0),
            new.admit(3, tick, 0.0),
            "tick {tick}"
        );
    }
    let split = LinkConfig {
        grape: Some(GrapeLinkConfig {
            delay_s: Some(0.0),
            ..GrapeLinkConfig::default()
        }),
        ..plain
    };
    assert_eq!(fates(LinkKind::Packet, &split), packets);
}

#[test]
fn the_grape_kinds_draws_have_keys_of_their_own() {
    let config = impaired();
    let packets = fates(LinkKind::Packet, &config);
    let grape = fates(LinkKind::Grape, &config);
    assert_eq!(grape, expected_fates(GRAPE_PURPOSE_OFFSET));
    // Same link, same values: the two kinds lose different packets. Of 1600 packets lost with
    // p = 0.3 each, independently, 1600 × 2 × 0.3 × 0.7 = 672 ± 20 differ in being lost.
    let lost = |a: &Admission| a.original == Fate::Dropped;
    let differ = packets
        .iter()
        .zip(&grape)
        .filter(|(p, g)| lost(p) != lost(g))
        .count();
    assert!(
        (572..772).contains(&differ),
        "{differ} of 1600 lost by one kind only"
    );
    let same_delay = packets.iter().zip(&grape).filter(|(p, g)| p == g).count();
    assert!(same_delay < 800, "{same_delay} of 1600 admitted alike");
}
