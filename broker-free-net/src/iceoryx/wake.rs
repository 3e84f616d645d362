//! Blocking until an event listener is notified, with fewer system calls than iceoryx2's own.
//!
//! iceoryx2's `Listener::timed_wait` on its unix-datagram event switches the socket to
//! blocking mode, sets a receive timeout, receives, then switches it back to non-blocking to
//! drain what is left: seven system calls per wait (four `fcntl`, a `setsockopt`, two
//! `recvfrom`). In the bare barrier ([`super::barrier`]) every peer waits once per tick and the
//! world at least once, so at 500 peers that is 3,500 system calls per tick. (A run's own
//! clock no longer waits on events: it is woken through the run's [`crate::broadcast`]
//! segment.) [`wait_notified`] instead drains with `try_wait`, which
//! keeps the socket non-blocking, and only if that found nothing blocks in one `poll(2)` on the
//! listener's file descriptor and drains again: four or five system calls, none of them
//! `fcntl` or `setsockopt`. The notifications consumed are the same.
//!
//! The drain before the `poll` is what makes it safe. A notifier writes to the socket only when
//! the listener's shared state says idle, and marks the state notified after writing; a drain
//! running at that moment can take the datagram before the mark is set, which leaves the state
//! notified with an empty socket. Later notifiers then see "notified" and write nothing, so a
//! bare `poll` would sleep through them; a drain resets the state, and finds their events,
//! first.

use std::fmt::Display;
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::{FileDescriptorBased, Node, ServiceName, ipc};
use iceoryx2::service::port_factory::event;

use super::IceoryxError;

/// The largest event id of every event service of a run: all notify with the default id 0.
/// iceoryx2 keeps one counter per possible id in the listener's shared memory (256 by default)
/// and a listener swaps every one of them back to zero whenever it drains: 256 atomic swaps over
/// 32 cache lines per wake-up, 4 % of all CPU at N = 500, against one with this setting.
const EVENT_ID_MAX: usize = 0;

/// Opens event service `name`, or creates it for `listeners` listeners and `notifiers`
/// notifiers on at most `nodes` nodes, as every event service of a run is made: notified with
/// id 0 alone ([`EVENT_ID_MAX`]) and waited on with [`wait_notified`]: the bare barrier's, and
/// the wake test's.
pub fn event_service(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    listeners: usize,
    notifiers: usize,
    nodes: usize,
) -> Result<event::PortFactory<ipc::Service>, IceoryxError> {
    node.service_builder(name)
        .event()
        .event_id_max_value(EVENT_ID_MAX)
        .max_listeners(listeners)
        .max_notifiers(notifiers)
        .max_nodes(nodes)
        .open_or_create()
        .map_err(|e| IceoryxError::service(name, e))
}

/// Blocks until `listener` (of event service `name`) is notified or `timeout` has passed, and
/// consumes its notifications. Returns early only on a notification, the timeout, or a signal
/// ([`IceoryxError::Interrupted`]); callers check their own condition and deadline after it.
pub fn wait_notified(
    name: &impl Display,
    listener: &Listener<ipc::Service>,
    timeout: Duration,
) -> Result<(), IceoryxError> {
    if drain(name, listener)? > 0 {
        return Ok(());
    }
    // SAFETY: the descriptor is only polled, never closed or read here; the listener owns it
    // and outlives this call.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let mut poll = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // Rounded up, so that a wait of less than a millisecond does not return at once.
    let millis = timeout.as_micros().div_ceil(1000).min(i32::MAX as u128) as i32;
    // SAFETY: `poll` points to one valid, initialized pollfd for the duration of the call.
    let ready = unsafe { libc::poll(&mut poll, 1, millis) };
    if ready < 0 {
        let error = std::io::Error::last_os_error();
        return Err(match error.kind() {
            std::io::ErrorKind::Interrupted => IceoryxError::Interrupted {
                service: name.to_string(),
            },
            _ => IceoryxError::wait(name, error),
        });
    }
    if poll.revents & (libc::POLLERR | libc::POLLNVAL) != 0 {
        return Err(IceoryxError::wait(
            name,
            format!(
                "the listener's socket reports an error (poll revents {:#x})",
                poll.revents
            ),
        ));
    }
    if ready > 0 {
        drain(name, listener)?;
    }
    Ok(())
}

/// Consumes what was notified to `listener` without blocking; returns how many notifications.
fn drain(name: &impl Display, listener: &Listener<ipc::Service>) -> Result<u64, IceoryxError> {
    listener.try_wait(|_| {}).map_err(|e| match e {
        ListenerWaitError::InterruptSignal => IceoryxError::Interrupted {
            service: name.to_string(),
        },
        e => IceoryxError::wait(name, e),
    })
}
