//! Panics end the service, never half of it.
//!
//! A panic kills only the thread or task it happens in: a service whose worker thread panicked
//! keeps its session and its liveliness token, looks alive to every peer and to its supervisor,
//! and does nothing from then on. Two tools make such a panic end the process with a non-zero
//! status instead, so that the supervisor (Compose `restart: on-failure`, a Kubernetes
//! Deployment) starts a clean one:
//!
//! - [`exit_on_panic`], for a binary's `main`: every panic, in any thread or task, exits with
//!   [`PANIC_EXIT_STATUS`] after the usual report;
//! - [`spawn_watched`], for a library's `run`: a named thread whose panic is caught and handed to
//!   the caller as a [`Panicked`] error, which `run` returns (its session, and with it the
//!   liveliness token, drops with it), without a process-wide hook that tests would trip.

use std::any::Any;
use std::thread::JoinHandle;
use tokio::sync::oneshot;

/// Exit status of a process ended by a panic (EX_SOFTWARE, "internal software error").
pub const PANIC_EXIT_STATUS: i32 = 70;

/// Makes any panic end the process with [`PANIC_EXIT_STATUS`] after the usual report; `what`
/// names the service in the last line it prints. Call it once, first thing in `main`.
pub fn exit_on_panic(what: &'static str) {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        report(info);
        eprintln!(
            "{what}: a thread or task panicked; exiting so that the supervisor restarts it clean"
        );
        std::process::exit(PANIC_EXIT_STATUS);
    }));
}

/// A watched thread panicked: its name and the panic's message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("thread `{thread}` panicked: {message}")]
pub struct Panicked {
    /// The thread's name.
    pub thread: String,
    /// The panic's message (`"(not a string)"` for a non-string payload).
    pub message: String,
}

/// The text of a panic payload.
pub fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(text) = payload.downcast_ref::<&str>() {
        (*text).to_owned()
    } else if let Some(text) = payload.downcast_ref::<String>() {
        text.clone()
    } else {
        "(not a string)".to_owned()
    }
}

/// A thread started by [`spawn_watched`].
#[derive(Debug)]
pub struct Watched<T> {
    handle: JoinHandle<()>,
    outcome: oneshot::Receiver<Result<T, Panicked>>,
}

impl<T> Watched<T> {
    /// Waits until the thread ends: its result, or why it panicked.
    pub async fn finished(&mut self) -> Result<T, Panicked> {
        match (&mut self.outcome).await {
            Ok(outcome) => outcome,
            // The sender is dropped without sending only if the thread died before `send`,
            // which `catch_unwind` rules out but for an abort, which ends the process anyway.
            Err(_) => Err(Panicked {
                thread: self.name(),
                message: "ended without a result".to_owned(),
            }),
        }
    }

    /// The thread's name.
    pub fn name(&self) -> String {
        self.handle.thread().name().unwrap_or_default().to_owned()
    }

    /// Joins the (finished or finishing) thread without blocking an async runtime's worker.
    pub fn join_blocking(self) {
        let _ = self.handle.join();
    }
}

/// Starts `body` on a thread named `name` and watches it: a panic in `body` is reported (the
/// panic hook prints it as usual) and handed to [`Watched::finished`] as [`Panicked`].
pub fn spawn_watched<T, F>(name: &str, body: F) -> std::io::Result<Watched<T>>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    let (tx, outcome) = oneshot::channel();
    let thread = name.to_owned();
    let handle = std::thread::Builder::new()
        .name(name.to_owned())
        .spawn(move || {
            // The body owns everything it touches and nothing of it is used after a panic:
            // asserting unwind safety is sound here.
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(body));
            let _ = tx.send(result.map_err(|payload| Panicked {
                thread,
                message: panic_message(payload.as_ref()),
            }));
        })?;
    Ok(Watched { handle, outcome })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_panic_in_a_watched_thread_is_an_error_for_its_owner() {
        let mut watched =
            spawn_watched("doomed", || -> u32 { panic!("index 7 out of range") }).expect("spawn");
        let err = watched.finished().await.expect_err("it panicked");
        assert_eq!(err.thread, "doomed");
        assert_eq!(err.message, "index 7 out of range");
        watched.join_blocking();
        let mut fine = spawn_watched("fine", || 42).expect("spawn");
        assert_eq!(fine.finished().await, Ok(42));
    }

    #[test]
    fn panic_messages_of_every_payload_kind() {
        assert_eq!(panic_message(&"static"), "static");
        assert_eq!(panic_message(&String::from("owned")), "owned");
        assert_eq!(panic_message(&7_u8), "(not a string)");
    }
}
