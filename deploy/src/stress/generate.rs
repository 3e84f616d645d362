//! One seed's scenario of a profile: the team resized, the churn drawn, the split written out
//! as `[[net.partitions]]`, and the run long enough for the settle window after the last
//! disturbance.

use broker_free_net::seeded::{Purpose, unit};

use super::profile::{Churn, Profile, Split};
use crate::input_error::InputError;
use crate::scenario::{
    self, RunPlan, Scenario, components_among, final_leader_graph, final_leader_hops, flapped,
};

/// Draws of a join's place before giving up on finding a clear one.
const JOIN_PLACE_ATTEMPTS: u64 = 200;
/// Draws of which leaders die, before a seed whose final graph always cuts its living leaders
/// apart is refused.
const CHURN_ATTEMPTS: u64 = 20;

/// A joining leader keeps this far from every target and obstacle (m): it enters where the
/// formations are not.
const JOIN_CLEARANCE_M: f64 = 2.0;

/// The scenario of one seed, ready to run.
pub struct SeedScenario {
    /// Its TOML, as `corral run` reads it.
    pub toml: String,
    /// The scenario.
    pub scenario: Scenario,
    /// When its last disturbance happens (s), and whether it ends at all: a split that never
    /// heals or a graph that flaps to the end does not.
    pub last_disturbance: Disturbances,
}

/// The disturbances of a scenario over time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disturbances {
    /// The time of the last one (s); 0 if there is none (a steady lossy channel is not a
    /// disturbance that ends: the invariants are judged under it).
    pub last_s: f64,
    /// Whether one of them lasts to the end of the run.
    pub endless: bool,
}

impl Disturbances {
    /// The disturbances of `scenario`: its faults, restarts and joins, the ends of its splits
    /// (a split's start if it never heals), its graph switches and a flapping graph's end.
    pub fn of(scenario: &Scenario) -> Disturbances {
        let mut last: f64 = 0.0;
        let mut endless = false;
        let times = (scenario.faults.iter().map(|f| f.t))
            .chain(scenario.restarts.iter().map(|r| r.t))
            .chain(scenario.joins.iter().map(|j| j.t))
            .chain(scenario.net.schedule.iter().map(|s| s.t));
        for t in times {
            last = last.max(t);
        }
        for p in &scenario.net.partitions {
            last = last.max(p.until.unwrap_or(p.t));
            endless |= p.until.is_none();
        }
        if let Some(f) = &scenario.net.flapping
            && f.period_s < scenario.run.duration_s
        {
            match f.until_s {
                Some(until) => last = last.max(until.min(scenario.run.duration_s)),
                None => endless = true,
            }
        }
        Disturbances {
            last_s: last,
            endless,
        }
    }
}

/// A field of `[[spawn]]` or of a list of the scenario's document.
fn entries<'a>(doc: &'a mut toml::Table, key: &str) -> &'a mut Vec<toml::Value> {
    let value = doc
        .entry(key)
        .or_insert_with(|| toml::Value::Array(Vec::new()));
    if !value.is_array() {
        *value = toml::Value::Array(Vec::new());
    }
    value.as_array_mut().expect("made an array above")
}

fn invalid(file: &str, field: &str, message: impl Into<String>) -> InputError {
    InputError::Invalid {
        file: file.into(),
        field: field.into(),
        message: message.into(),
    }
}

/// Reads `doc` as a scenario; `place` names it in errors.
fn read(doc: &toml::Table, place: &str) -> Result<Scenario, InputError> {
    let text = toml::to_string(doc).map_err(|e| invalid(place, "", e.to_string()))?;
    scenario::parse(&text, place)
}

/// Resizes the team to `robots` leaders and followers: the `[[spawn]]` groups share what the
/// listed robots leave, in proportion to their counts (largest remainders), at least one each.
fn resize(
    doc: &mut toml::Table,
    scenario: &Scenario,
    robots: usize,
    file: &str,
) -> Result<(), InputError> {
    let listed = scenario.leaders.len() + scenario.followers.len();
    let groups: Vec<usize> = scenario.spawn.iter().map(|s| s.count).collect();
    if groups.is_empty() || robots < listed + groups.len() {
        return Err(invalid(
            file,
            "robots",
            format!(
                "the team has {listed} listed robots and {} [[spawn]] groups: expected at least \
                 {} robots, got {robots}",
                groups.len(),
                listed + groups.len().max(1)
            ),
        ));
    }
    let spawned = robots - listed;
    let total: usize = groups.iter().sum::<usize>().max(1);
    let exact: Vec<f64> = (groups.iter())
        .map(|&c| c as f64 * spawned as f64 / total as f64)
        .collect();
    let mut counts: Vec<usize> = exact.iter().map(|x| (x.floor() as usize).max(1)).collect();
    let mut order: Vec<usize> = (0..counts.len()).collect();
    order.sort_by(|&a, &b| (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())));
    let mut k = 0;
    while counts.iter().sum::<usize>() < spawned {
        counts[order[k % order.len()]] += 1;
        k += 1;
    }
    while counts.iter().sum::<usize>() > spawned {
        let largest = (0..counts.len())
            .max_by_key(|&i| counts[i])
            .expect("groups exist");
        counts[largest] -= 1;
    }
    for (i, count) in counts.into_iter().enumerate() {
        crate::experiment::set_field(
            doc,
            &format!("spawn[{i}].count"),
            toml::Value::Integer(count as i64),
        )
        .map_err(|e| invalid(file, "robots", e))?;
    }
    Ok(())
}

/// A draw in [0, 1) for the churn of `seed`: `what` and `k` say which.
fn draw(seed: u64, what: u64, k: u64) -> f64 {
    unit(&[seed, Purpose::Churn.key(), what, k])
}

/// Adds the churn of `seed` to `doc`: `[[faults]]`, `[[restarts]]` and `[[joins]]` entries.
/// `attempt` 0 is the seed's first draw of which leaders die; a later attempt draws them again
/// (the times stay the seed's).
fn add_churn(
    doc: &mut toml::Table,
    scenario: &Scenario,
    churn: &Churn,
    (seed, attempt): (u64, u64),
    file: &str,
) -> Result<(), InputError> {
    let p = scenario.targets.len() as u64;
    let leaders = scenario.team_size().0 as u64;
    let first_follower = p + leaders + scenario.joins.len() as u64;
    let names_follower = (scenario.faults.iter().map(|f| f.robot))
        .chain(scenario.restarts.iter().map(|r| r.robot))
        .any(|id| u64::from(id) >= first_follower);
    if churn.joins > 0 && names_follower {
        return Err(invalid(
            file,
            "churn.joins",
            "the base's faults or restarts name followers, whose ids the joining leaders would \
             shift: expected no joins, or faults of leaders only",
        ));
    }
    let dt = scenario.world.dt;
    let window = churn.until_s - churn.from_s;
    // A random order of the starting leaders (Fisher–Yates); the first ones die.
    let mut order: Vec<u64> = (p..p + leaders).collect();
    let shuffle = if attempt == 0 { 0 } else { 3 + attempt };
    for i in (1..order.len()).rev() {
        let j = (draw(seed, shuffle, i as u64) * (i + 1) as f64) as usize;
        order.swap(i, j.min(i));
    }
    let kills = (churn.kill_share * leaders as f64).round() as usize;
    let restarts = (churn.restart_share * kills as f64).round() as usize;
    let on_tick = |t: f64| (t / dt).round() * dt;
    for (k, &robot) in order.iter().take(kills).enumerate() {
        let t = on_tick(churn.from_s + draw(seed, 1, k as u64) * window);
        let mut fault = toml::Table::new();
        fault.insert("robot".into(), toml::Value::Integer(robot as i64));
        fault.insert("t".into(), toml::Value::Float(t));
        entries(doc, "faults").push(toml::Value::Table(fault));
        if k < restarts {
            // Between the kill (a tick after it at least) and the end of the window.
            let after = (t + dt).min(churn.until_s);
            let back =
                on_tick(after + draw(seed, 2, k as u64) * (churn.until_s - after)).max(t + dt);
            let mut restart = toml::Table::new();
            restart.insert("robot".into(), toml::Value::Integer(robot as i64));
            restart.insert("t".into(), toml::Value::Float(back));
            entries(doc, "restarts").push(toml::Value::Table(restart));
        }
    }
    for j in 0..churn.joins as u64 {
        let t = on_tick(churn.from_s + draw(seed, 3, j) * window);
        let position = join_place(scenario, seed, j).ok_or_else(|| {
            invalid(
                file,
                "churn.joins",
                format!(
                    "no clear place to join found in {JOIN_PLACE_ATTEMPTS} draws ({JOIN_CLEARANCE_M} m \
                     from every target and obstacle)"
                ),
            )
        })?;
        let mut join = toml::Table::new();
        join.insert("t".into(), toml::Value::Float(t));
        join.insert(
            "position".into(),
            toml::Value::Array(position.iter().map(|&x| toml::Value::Float(x)).collect()),
        );
        entries(doc, "joins").push(toml::Value::Table(join));
    }
    Ok(())
}

/// A place inside the arena, [`JOIN_CLEARANCE_M`] from every target and obstacle, for the
/// `j`-th joining leader of `seed`.
fn join_place(scenario: &Scenario, seed: u64, j: u64) -> Option<[f64; 2]> {
    let arena = &scenario.world.arena;
    let obstacles = scenario.world.validate().unwrap_or_default();
    (0..JOIN_PLACE_ATTEMPTS).find_map(|attempt| {
        let at = |axis: usize| {
            let (lo, hi) = (arena.min[axis] + 1.0, arena.max[axis] - 1.0);
            lo + draw(seed, 4 + axis as u64, j * JOIN_PLACE_ATTEMPTS + attempt) * (hi - lo)
        };
        let p = [at(0), at(1)];
        let far = |q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]) >= JOIN_CLEARANCE_M;
        let clear = scenario.targets.iter().all(|t| far(t.position))
            && obstacles
                .iter()
                .all(|o| o.signed_distance(p) >= JOIN_CLEARANCE_M);
        clear.then_some(p)
    })
}

/// Adds `split` as a `[[net.partitions]]` entry: the robots that start (or join) left of the
/// arena's vertical midline against those right of it, targets and followers included.
fn add_split(doc: &mut toml::Table, plan: &RunPlan, split: &Split) {
    let arena = &plan.scenario.world.arena;
    let middle = 0.5 * (arena.min[0] + arena.max[0]);
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for (id, body) in plan.bodies.iter().enumerate() {
        let side = if body.position[0] < middle {
            &mut left
        } else {
            &mut right
        };
        side.push(toml::Value::Integer(id as i64));
    }
    let mut entry = toml::Table::new();
    entry.insert("t".into(), toml::Value::Float(split.t));
    if let Some(until) = split.until {
        entry.insert("until".into(), toml::Value::Float(until));
    }
    let groups = [left, right].into_iter().filter(|g| !g.is_empty());
    entry.insert(
        "groups".into(),
        toml::Value::Array(groups.map(toml::Value::Array).collect()),
    );
    let net = doc
        .entry("net")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let Some(net) = net.as_table_mut() {
        entries(net, "partitions").push(toml::Value::Table(entry));
    }
}

/// The scenario of `profile` for `seed`, its team resized to `robots` (leaders and followers)
/// if given (else to the profile's own `robots`, if it sets one).
///
/// Churn is drawn so that the leaders alive at the end stay connected in the graph in force at
/// the end, as the paper's agreement presumes: a draw whose permanent kills would cut them apart
/// (a leader whose only neighbours die) is drawn again, up to [`CHURN_ATTEMPTS`] times.
pub fn for_seed(
    profile: &Profile,
    seed: u64,
    robots: Option<usize>,
) -> Result<SeedScenario, InputError> {
    for attempt in 0..CHURN_ATTEMPTS {
        let s = draw_seed(profile, (seed, attempt), robots)?;
        if profile.churn.is_none() || final_graph(&s, seed).1.is_empty() {
            return Ok(s);
        }
    }
    Err(invalid(
        &profile.file,
        "churn",
        format!(
            "in {CHURN_ATTEMPTS} draws of seed {seed}'s kills the final graph always cut the \
             leaders alive at the end apart: expected a smaller kill_share, a larger \
             restart_share or a denser graph"
        ),
    ))
}

/// One draw of seed `seed`'s scenario, its churn drawn for the `attempt`-th time.
fn draw_seed(
    profile: &Profile,
    (seed, attempt): (u64, u64),
    robots: Option<usize>,
) -> Result<SeedScenario, InputError> {
    let file = profile.file.as_str();
    let place = format!("{file} (seed {seed})");
    let mut doc = profile.base.clone();
    let base = read(&doc, &place)?;
    if let Some(n) = robots.or(profile.robots) {
        resize(&mut doc, &base, n, file)?;
    }
    if let Some(churn) = &profile.churn {
        let resized = read(&doc, &place)?;
        add_churn(&mut doc, &resized, churn, (seed, attempt), file)?;
    }
    if let Some(split) = &profile.split {
        let joined = read(&doc, &place)?;
        let plan = RunPlan::new(profile.name.clone(), joined, seed);
        add_split(&mut doc, &plan, split);
    }
    if let Some(settle) = profile.settle_s {
        let disturbed = read(&doc, &place)?;
        let last = Disturbances::of(&disturbed).last_s;
        crate::experiment::set_field(
            &mut doc,
            "run.duration_s",
            toml::Value::Float(last + settle),
        )
        .map_err(|e| invalid(file, "settle_s", e))?;
    }
    let toml = toml::to_string(&doc).map_err(|e| invalid(file, "", e.to_string()))?;
    let scenario = scenario::parse(&toml, &place)?;
    scenario.check_layout(&place, seed)?;
    let last_disturbance = Disturbances::of(&scenario);
    Ok(SeedScenario {
        toml,
        scenario,
        last_disturbance,
    })
}

/// The leaders' graph in force at the end of seed `seed`'s run (a flapping graph drawn for
/// that seed, as the run draws it): its diameter, and the live leaders' components (robot ids)
/// if it cuts them apart.
pub fn final_graph(s: &SeedScenario, seed: u64) -> (Option<usize>, Vec<Vec<u32>>) {
    let leaders = s.scenario.leaders_over_the_run();
    let net = flapped(&s.scenario, leaders, seed);
    let dt = s.scenario.world.dt;
    let first = s.scenario.targets.len() as u32;
    let cut_apart = final_leader_graph(&net, leaders, dt).map_or_else(Vec::new, |graph| {
        let alive: Vec<usize> = (live_leaders_at_end(&s.scenario).iter())
            .map(|&id| (id - first) as usize)
            .collect();
        let parts = components_among(&graph, &alive);
        let ids = |part: Vec<usize>| part.into_iter().map(|i| i as u32 + first).collect();
        if parts.len() > 1 {
            parts.into_iter().map(ids).collect()
        } else {
            Vec::new()
        }
    });
    (final_leader_hops(&net, leaders, dt), cut_apart)
}

/// The leaders of `scenario` alive at its end (robot ids): the starting ones and the joining
/// ones, less those killed and not restarted after.
pub fn live_leaders_at_end(scenario: &Scenario) -> Vec<u32> {
    let p = scenario.targets.len() as u32;
    let leaders = scenario.leaders_over_the_run() as u32;
    (p..p + leaders)
        .filter(|&id| {
            let last_kill = (scenario.faults.iter())
                .filter(|f| f.robot == id)
                .map(|f| f.t)
                .reduce(f64::max);
            let last_restart = (scenario.restarts.iter())
                .filter(|r| r.robot == id)
                .map(|r| r.t)
                .reduce(f64::max);
            !last_kill.is_some_and(|k| last_restart.is_none_or(|r| r < k))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stress::profile;

    #[test]
    fn kills_that_would_cut_the_living_apart_are_drawn_again() {
        let p = profile::load("everything").unwrap();
        // Seed 5's first draw kills robot 9 for good, robot 3's one neighbour in its final
        // flapping graph: the living would be [3] | the other 13.
        let first = draw_seed(&p, (5, 0), None).unwrap();
        assert_eq!(final_graph(&first, 5).1[0], [3]);
        let drawn = for_seed(&p, 5, None).unwrap();
        assert!(
            final_graph(&drawn, 5).1.is_empty(),
            "the living are connected"
        );
        assert_eq!(drawn.scenario.faults.len(), first.scenario.faults.len());
        // A seed whose first draw keeps them connected keeps that draw.
        let kept = draw_seed(&p, (1, 0), None).unwrap();
        assert!(final_graph(&kept, 1).1.is_empty());
        assert_eq!(for_seed(&p, 1, None).unwrap().toml, kept.toml);
    }

    #[test]
    fn churn_is_drawn_from_the_seed_within_its_window() {
        let p = profile::load("churn").unwrap();
        let a = for_seed(&p, 1, Some(16)).unwrap();
        let b = for_seed(&p, 1, Some(16)).unwrap();
        let c = for_seed(&p, 2, Some(16)).unwrap();
        assert_eq!(a.toml, b.toml, "the same seed, the same churn");
        assert_ne!(a.toml, c.toml, "another seed, another churn");
        let churn = p.churn.as_ref().unwrap();
        let s = &a.scenario;
        let leaders = s.team_size().0;
        assert_eq!(
            s.faults.len(),
            (churn.kill_share * leaders as f64).round() as usize
        );
        assert_eq!(
            s.restarts.len(),
            (churn.restart_share * s.faults.len() as f64).round() as usize
        );
        assert_eq!(s.joins.len(), churn.joins);
        for t in s
            .faults
            .iter()
            .map(|f| f.t)
            .chain(s.joins.iter().map(|j| j.t))
        {
            assert!((churn.from_s..churn.until_s + 1e-9).contains(&t), "{t}");
        }
        for r in &s.restarts {
            let kill = s.faults.iter().find(|f| f.robot == r.robot).unwrap();
            assert!(r.t > kill.t && r.t <= churn.until_s + 1e-9);
        }
        let ends = a.last_disturbance.last_s;
        assert!((s.run.duration_s - ends - p.settle_s.unwrap()).abs() < 1e-9);
        assert_eq!(
            live_leaders_at_end(s).len(),
            leaders + s.joins.len() - (s.faults.len() - s.restarts.len())
        );
    }

    #[test]
    fn a_split_cuts_the_arena_in_halves_and_a_resized_team_keeps_its_groups() {
        let p = profile::load("partition").unwrap();
        let s = for_seed(&p, 3, Some(24)).unwrap().scenario;
        let (leaders, followers) = s.team_size();
        assert_eq!(leaders + followers, 24);
        let split = &s.net.partitions[0];
        assert_eq!(split.groups.len(), 2);
        let everyone: usize = split.groups.iter().map(Vec::len).sum();
        assert_eq!(everyone, s.targets.len() + 24, "every robot is on one side");
        let refused = for_seed(&p, 3, Some(1)).err().unwrap().to_string();
        assert!(refused.contains("robots"), "{refused}");
    }

    #[test]
    fn a_split_that_never_heals_is_an_endless_disturbance() {
        let mut p = profile::load("partition").unwrap();
        p.split.as_mut().unwrap().until = None;
        let s = for_seed(&p, 1, None).unwrap();
        assert!(s.last_disturbance.endless);
    }
}
