//! A robot's state board: every state written reaches a reader exactly once as long as the
//! writer writes at most twice between two reads (the lockstep clock's guarantee), a new reader
//! hears nothing written before it, a robot starting again under its old id is heard, and what
//! a peer writes reaches the receiver's checks untouched.

mod iceoryx_common;

use broker_free_net::iceoryx::board::{StateReader, StateWriter};
use broker_free_net::message::{RobotId, Role, StateMsg};
use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use iceoryx_common::TestRun;

const MAX_READERS: usize = 4;

fn state(sender: RobotId, tick: u64) -> StateMsg {
    StateMsg {
        sender,
        role: Role::Follower as u8,
        flags: StateMsg::FLAG_ACTIVE,
        reserved: [0; 2],
        cluster: 0,
        tick,
        position: [tick as f64, -(tick as f64)],
        offset: [0.0; 2],
        ..StateMsg::ZEROED
    }
}

fn ticks(reader: &mut StateReader) -> Vec<u64> {
    let mut got = Vec::new();
    reader.receive(|s| got.push(s.tick));
    got
}

#[test]
fn every_state_reaches_a_reader_once_in_write_order() {
    let run = TestRun::new("board");
    let ns = &run.ns;
    {
        let node = ns.node("agent-0").unwrap();
        let other = ns.node("agent-1").unwrap();
        // The reader comes first and makes the board; the writer takes it over.
        let mut early = StateReader::new(&other, ns, 0, MAX_READERS).unwrap();
        let mut writer = StateWriter::new(&node, ns, 0, MAX_READERS).unwrap();
        assert_eq!(ticks(&mut early), Vec::<u64>::new());
        writer.write(&state(0, 1));
        assert_eq!(ticks(&mut early), vec![1]);
        assert_eq!(ticks(&mut early), Vec::<u64>::new());
        // Two writes between two reads: both arrive, oldest first.
        writer.write(&state(0, 2));
        writer.write(&state(0, 3));
        assert_eq!(ticks(&mut early), vec![2, 3]);
        // A reader made now hears only what comes after.
        let mut late = StateReader::new(&other, ns, 0, MAX_READERS).unwrap();
        assert_eq!(ticks(&mut late), Vec::<u64>::new());
        writer.write(&state(0, 4));
        assert_eq!(ticks(&mut late), vec![4]);
        assert_eq!(ticks(&mut early), vec![4]);
        let mut whole = None;
        late.receive(|s| whole = Some(s));
        assert_eq!(whole, None);
        writer.write(&state(0, 5));
        late.receive(|s| whole = Some(s));
        assert_eq!(whole, Some(state(0, 5)));
        // Nothing is judged here: a state with a NaN and a forged sender is handed on as it
        // was written, for the receiver's checks to refuse and count.
        let mut garbage = state(0, 6);
        garbage.sender = RobotId::MAX;
        garbage.position[0] = f64::NAN;
        writer.write(&garbage);
        let mut got = None;
        late.receive(|s| got = Some(s));
        let got = got.expect("the garbage state");
        assert_eq!(got.sender, RobotId::MAX);
        assert!(got.position[0].is_nan());
        assert_eq!(ticks(&mut early), vec![5, 6]);

        // The robot's process ends and a new one starts under the same id: its states, whose
        // ticks start over, order after the old ones.
        drop(writer);
        let mut again = StateWriter::new(&node, ns, 0, MAX_READERS).unwrap();
        again.write(&state(0, 0));
        assert_eq!(ticks(&mut early), vec![0]);
        again.write(&state(0, 1));
        again.write(&state(0, 2));
        assert_eq!(ticks(&mut early), vec![1, 2]);
        // A reader made during the second life starts on it and hears only what comes after.
        let mut second = StateReader::new(&other, ns, 0, MAX_READERS).unwrap();
        assert_eq!(ticks(&mut second), Vec::<u64>::new());
        again.write(&state(0, 3));
        assert_eq!(ticks(&mut second), vec![3]);
        // A third process, and a fourth after one that wrote nothing (its life is taken
        // again), while `early` does not read: it first finishes the second life, then moves
        // on to the newest written one.
        drop(again);
        let mut third = StateWriter::new(&node, ns, 0, MAX_READERS).unwrap();
        third.write(&state(0, 0));
        drop(third);
        drop(StateWriter::new(&node, ns, 0, MAX_READERS).unwrap());
        let mut fourth = StateWriter::new(&node, ns, 0, MAX_READERS).unwrap();
        fourth.write(&state(0, 10));
        assert_eq!(ticks(&mut early), vec![3]);
        assert_eq!(ticks(&mut early), vec![10]);
        assert_eq!(ticks(&mut second), vec![10]);
        fourth.write(&state(0, 11));
        assert_eq!(ticks(&mut early), vec![11]);
        assert_eq!(ticks(&mut second), vec![11]);
    }
    run.finish();
}

#[test]
fn a_board_refuses_more_readers_than_it_was_made_for() {
    let run = TestRun::new("boardfull");
    let ns = &run.ns;
    {
        let node = ns.node("agent-0").unwrap();
        let _writer = StateWriter::new(&node, ns, 0, 1).unwrap();
        let _one = StateReader::new(&node, ns, 0, 1).unwrap();
        let err = StateReader::new(&node, ns, 0, 1)
            .err()
            .expect("a second reader");
        assert!(err.to_string().contains("state/0"), "{err}");
    }
    run.finish();
}

/// The file of the static description of run `ns`'s only service (iceoryx2 0.10 names it
/// `<prefix><hash>.service`).
fn only_service_file(ns: &broker_free_net::iceoryx::RunNamespace) -> std::path::PathBuf {
    let mine: Vec<_> = ns
        .leftover_files()
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".service"))
        .collect();
    assert_eq!(mine.len(), 1, "{mine:?}");
    mine[0].clone()
}

/// How long a reader of robot 0's board takes to get it (it must) when the board's creator
/// stalls for `stall` halfway: with the file of the board's description there, holding either
/// nothing yet (`finished` false: the permissions iceoryx2 gives the file while writing it) or
/// the whole description (`finished`: the board's own shared memory not made yet).
fn read_behind_a_stalled_creator(finished: bool, stall: Duration) -> Duration {
    let run = TestRun::new("boardstall");
    let ns = &run.ns;
    // Where and how robot 0's board is described: made once, then removed with its node.
    let (file, description) = {
        let node = ns.node("agent-1").unwrap();
        let _reader = StateReader::new(&node, ns, 0, MAX_READERS).unwrap();
        let file = only_service_file(ns);
        let description = std::fs::read(&file).unwrap();
        (file, description)
    };
    assert!(!file.exists(), "the board went with its last node");
    let (contents, mode) = if finished {
        (description, 0o400)
    } else {
        (Vec::new(), 0o600)
    };
    std::fs::write(&file, contents).unwrap();
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(mode)).unwrap();
    let creator = {
        let (file, ns) = (file.clone(), ns.clone());
        std::thread::spawn(move || {
            std::thread::sleep(stall);
            // The creator goes on: it gives up its half-made board and makes it whole.
            std::fs::remove_file(&file).unwrap();
            let node = ns.node("agent-0").unwrap();
            let mut writer = StateWriter::new(&node, &ns, 0, MAX_READERS).unwrap();
            writer.write(&state(0, 1));
            node
        })
    };
    let started = Instant::now();
    let node = ns.node("agent-1").unwrap();
    let reader = StateReader::new(&node, ns, 0, MAX_READERS);
    let waited = started.elapsed();
    let writer_node = creator.join().unwrap();
    assert!(
        reader.is_ok(),
        "finished {finished}: {}",
        reader.err().unwrap()
    );
    drop((reader, node, writer_node));
    run.finish();
    waited
}

#[test]
fn a_reader_waits_for_a_board_whose_creator_stalls_halfway() {
    let stall = Duration::from_millis(1_500);
    // Unfinished, iceoryx2 itself waits (up to the run's creation timeout); finished, the board
    // looks corrupted to an opener and exists to a creator, and corral's retries wait: the
    // window a hundred immediate retries (about 11 ms) missed while hundreds of agents started.
    for finished in [false, true] {
        let waited = read_behind_a_stalled_creator(finished, stall);
        assert!(waited >= stall, "finished {finished}: {waited:?}");
    }
}
