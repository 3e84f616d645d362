//! Blocking on an event listener with `wait_notified`: it sleeps until a notification or the
//! timeout, consumes what was notified, and wakes for a notifier in another thread.

mod iceoryx_common;

use std::time::{Duration, Instant};

use broker_free_net::iceoryx::wake::{event_service, wait_notified};
use iceoryx_common::TestRun;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{Node, ServiceName, ipc};
use iceoryx2::service::port_factory::event::PortFactory;

/// Event service `name` as a run makes it, with a listener and a notifier on it.
fn event(
    node: &Node<ipc::Service>,
    name: &ServiceName,
) -> (
    PortFactory<ipc::Service>,
    Listener<ipc::Service>,
    Notifier<ipc::Service>,
) {
    // One listener; a notifier on this node and one on another thread's.
    let service = event_service(node, name, 1, 2, 2).expect("event service");
    let listener = service.listener_builder().create().expect("listener");
    let notifier = service.notifier_builder().create().expect("notifier");
    (service, listener, notifier)
}

#[test]
fn a_wait_ends_on_a_notification_or_at_its_timeout_and_consumes_the_notifications() {
    let run = TestRun::new("wake");
    {
        let node = run.ns.node("waker").expect("node");
        let name = run.ns.service_name(&["wake"]).expect("service name");
        let (_service, listener, notifier) = event(&node, &name);

        // Nothing notified: the wait lasts its timeout (rounded up to whole milliseconds).
        let timeout = Duration::from_micros(30_500);
        let started = Instant::now();
        wait_notified(&name, &listener, timeout).expect("a quiet wait");
        assert!(started.elapsed() >= timeout, "{:?}", started.elapsed());

        // Notified before the wait: it returns at once, and the notification is consumed, so
        // the next wait sleeps again.
        notifier.notify().expect("notify");
        notifier.notify().expect("notify again");
        let started = Instant::now();
        wait_notified(&name, &listener, Duration::from_secs(10)).expect("a notified wait");
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "woken by the notification"
        );
        let started = Instant::now();
        wait_notified(&name, &listener, Duration::from_millis(20)).expect("a quiet wait");
        assert!(
            started.elapsed() >= Duration::from_millis(20),
            "both were consumed"
        );

        // Notified by another thread's notifier while blocked (or just before: either way the
        // wait must end well before its timeout).
        let ns = run.ns.clone();
        let other = std::thread::spawn(move || -> Result<(), String> {
            let node = ns.node("other").map_err(|e| e.to_string())?;
            let name = ns.service_name(&["wake"]).map_err(|e| e.to_string())?;
            let service = node.service_builder(&name).event().open();
            let service = service.map_err(|e| format!("{e:?}"))?;
            let notifier = service.notifier_builder().create();
            let notifier = notifier.map_err(|e| format!("{e:?}"))?;
            std::thread::sleep(Duration::from_millis(50));
            notifier.notify().map(|_| ()).map_err(|e| format!("{e:?}"))
        });
        let started = Instant::now();
        wait_notified(&name, &listener, Duration::from_secs(10)).expect("woken");
        let waited = started.elapsed();
        other.join().expect("notifier thread").expect("notified");
        assert!(waited < Duration::from_secs(5), "{waited:?}");
    }
    run.finish();
}

/// The state a drain racing a notifier can leave behind: the listener's shared state says
/// "notified" but its socket is empty (the drain took the datagram before the notifier marked
/// the state). Made here by taking the datagram straight off the socket. Notifiers write no
/// datagram while the state says "notified", so a wait that only polled the socket would sleep
/// through this notification and every later one; `wait_notified` must not.
#[test]
fn a_notified_listener_with_an_empty_socket_still_wakes() {
    use iceoryx2::prelude::FileDescriptorBased;

    let run = TestRun::new("wake-stolen");
    {
        let node = run.ns.node("listener").expect("node");
        let name = run.ns.service_name(&["stolen"]).expect("service name");
        let (_service, listener, notifier) = event(&node, &name);
        let fd = unsafe { listener.file_descriptor().native_handle() };
        let steal = || {
            let mut byte = [0u8; 64];
            // SAFETY: a non-blocking read of at most 64 bytes into a 64-byte buffer.
            unsafe { libc::recv(fd, byte.as_mut_ptr().cast(), byte.len(), libc::MSG_DONTWAIT) }
        };
        notifier.notify().expect("notify");
        assert!(steal() > 0, "the notification's datagram was on the socket");
        for round in 0..3 {
            let started = Instant::now();
            wait_notified(&name, &listener, Duration::from_secs(3)).expect("wait");
            assert!(
                started.elapsed() < Duration::from_secs(1),
                "round {round}: slept {:?} through a notification",
                started.elapsed()
            );
            notifier.notify().expect("notify again");
        }
    }
    run.finish();
}
