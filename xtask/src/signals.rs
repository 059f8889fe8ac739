//! SIGINT and SIGTERM (Ctrl-C, a scheduler's notice) during any command.
//!
//! The first asks the run to stop at its next safe point
//! ([`forefly_train::Observer::stop_requested`], which the progress bars
//! answer from here): a training step writes a checkpoint and the command
//! exits with 128 + the signal's number, saying where `--resume` continues.
//! A phase that never asks (evaluation, rendering, `gen-data`) has nothing
//! to save: when nothing has asked within [`UNASKED`], or the run has not
//! ended within [`GRACE`] of the signal, or a second signal comes, the
//! process exits at once. That is safe at any instant, as a `kill -9` is
//! (docs/limits.md, "Faults"): every file the commands write is written
//! whole under a scratch name and renamed into place, checkpoints as whole
//! folders, and the run folder's lock goes with the process.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

/// How long after a signal a run that never asked whether to stop has
/// before the process exits.
pub(crate) const UNASKED: Duration = Duration::from_secs(2);
/// How long after a signal a run that did ask has to write its checkpoint
/// and end.
pub(crate) const GRACE: Duration = Duration::from_secs(30);

/// The first signal's number, 0 before one.
static RECEIVED: AtomicI32 = AtomicI32::new(0);
/// Whether the run asked [`stop_requested`] since the signal.
static ASKED: AtomicBool = AtomicBool::new(false);

/// Starts the thread that receives SIGINT and SIGTERM for this process.
pub(crate) fn install() -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])?;
        std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                let mut first: Option<Instant> = None;
                loop {
                    for sig in signals.pending() {
                        if first.is_some() {
                            exit_now(sig, "a second signal");
                        }
                        RECEIVED.store(sig, Ordering::SeqCst);
                        first = Some(Instant::now());
                        eprintln!(
                            "\n{}: stopping at the next safe point (a training step writes a checkpoint first); a second signal exits at once",
                            name(sig)
                        );
                    }
                    if let Some(at) = first {
                        let sig = RECEIVED.load(Ordering::SeqCst);
                        if !ASKED.load(Ordering::SeqCst) && at.elapsed() > UNASKED {
                            exit_now(sig, "nothing to save in this phase");
                        }
                        if at.elapsed() > GRACE {
                            exit_now(sig, "no safe point reached in time");
                        }
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            })?;
    }
    Ok(())
}

/// Whether a signal asked the run to stop (the progress bars' answer to
/// [`forefly_train::Observer::stop_requested`]).
pub(crate) fn stop_requested() -> bool {
    let stop = received().is_some();
    if stop {
        ASKED.store(true, Ordering::SeqCst);
    }
    stop
}

/// The first signal received, if any.
pub(crate) fn received() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        sig => Some(sig),
    }
}

/// The exit status for a run ended by `sig`: 128 + its number, as a shell
/// reports a process the signal killed.
pub(crate) fn exit_code(sig: i32) -> u8 {
    u8::try_from(128 + sig).unwrap_or(1)
}

fn name(sig: i32) -> &'static str {
    match sig {
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "signal",
    }
}

fn exit_now(sig: i32, why: &str) -> ! {
    eprintln!(
        "{}: exiting now ({why}); the last complete checkpoint and every file written whole are kept",
        name(sig)
    );
    std::process::exit(i32::from(exit_code(sig)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signals_exit_as_a_shell_reports_them() {
        assert_eq!(exit_code(2), 130);
        assert_eq!(exit_code(15), 143);
        assert_eq!(name(15), "SIGTERM");
    }
}
