//! Stopping on a signal. SIGINT (Ctrl-C), SIGTERM (`kill`, a batch system's time limit or
//! preemption) and SIGHUP (the terminal closed) each reach the command's own handler, which
//! ends its work the way Ctrl-C always did: a training run saves a checkpoint, an evaluation
//! removes the trace it had not finished, the session puts the terminal back. A signal the
//! process was started with ignored stays ignored: `nohup` ignores SIGHUP, and a shell script
//! starts its `&` jobs with SIGINT ignored, so that Ctrl-C on the script's terminal does not
//! reach them.

use anyhow::Context;
use signal_hook::consts::signal::{SIGHUP, SIGINT, SIGTERM};
use std::sync::atomic::{AtomicI32, Ordering};

/// A signal that asks the process to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    Interrupt,
    Terminate,
    Hangup,
}

impl Stop {
    const ALL: [Stop; 3] = [Stop::Interrupt, Stop::Terminate, Stop::Hangup];

    fn number(self) -> i32 {
        match self {
            Stop::Interrupt => SIGINT,
            Stop::Terminate => SIGTERM,
            Stop::Hangup => SIGHUP,
        }
    }

    fn of(number: i32) -> Option<Stop> {
        Stop::ALL.into_iter().find(|s| s.number() == number)
    }

    pub fn name(self) -> &'static str {
        match self {
            Stop::Interrupt => "SIGINT",
            Stop::Terminate => "SIGTERM",
            Stop::Hangup => "SIGHUP",
        }
    }

    /// How a message names it after "interrupted": Ctrl-C needs no name, the others do.
    pub fn by(self) -> &'static str {
        match self {
            Stop::Interrupt => "",
            Stop::Terminate => " by SIGTERM",
            Stop::Hangup => " by SIGHUP",
        }
    }

    /// Whether the signal comes more than once for one event: a terminal that closes sends
    /// SIGHUP from the shell (to its jobs) and again from the kernel (to the session), a
    /// fraction of a millisecond apart (0.3 ms under strace here). Such a repeat is not the user's second signal.
    pub fn repeats(self) -> bool {
        self == Stop::Hangup
    }

    /// The shell's status for a command the signal ended: 130, 143, 129.
    pub fn exit_code(self) -> i32 {
        128 + self.number()
    }
}

/// The first stop signal this process received (0: none yet).
static FIRST: AtomicI32 = AtomicI32::new(0);

/// The first stop signal a [`watch`] saw, if any: what the command's exit status reports.
pub fn received() -> Option<Stop> {
    Stop::of(FIRST.load(Ordering::SeqCst))
}

/// The exit status of a command that stopped early because of a signal: the first one's, else
/// 130 (a stop the caller made itself, as Ctrl-C would).
pub fn exit_code() -> i32 {
    received().map_or(130, Stop::exit_code)
}

/// From now on, calls `on_stop` on a thread of its own for every SIGINT, SIGTERM and SIGHUP the
/// process receives, of those it was not started with ignored. One watch per process: a second
/// one would see the same signals.
pub fn watch(mut on_stop: impl FnMut(Stop) + Send + 'static) -> anyhow::Result<()> {
    let watched: Vec<i32> = Stop::ALL
        .into_iter()
        .filter(|&s| heeded(s))
        .map(Stop::number)
        .collect();
    if watched.is_empty() {
        return Ok(());
    }
    let mut signals =
        signal_hook::iterator::Signals::new(&watched).context("installing the signal handlers")?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            for n in signals.forever() {
                if let Some(stop) = Stop::of(n) {
                    let _ = FIRST.compare_exchange(0, n, Ordering::SeqCst, Ordering::SeqCst);
                    on_stop(stop);
                }
            }
        })
        .context("starting the signal thread")?;
    Ok(())
}

/// Whether `stop` can stop this process: a [`watch`] takes it unless it was started ignored.
pub fn heeded(stop: Stop) -> bool {
    !ignored(stop.number())
}

/// Whether `signal`'s disposition is "ignore" (inherited through exec, as `nohup` and shells
/// arrange it).
fn ignored(signal: i32) -> bool {
    // SAFETY: a null `act` only reads the current action into `old`, which is a plain C struct
    // that all-zero bytes initialise.
    unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        libc::sigaction(signal, std::ptr::null(), &mut old) == 0
            && old.sa_sigaction == libc::SIG_IGN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_are_the_shells() {
        assert_eq!(Stop::Interrupt.exit_code(), 130);
        assert_eq!(Stop::Terminate.exit_code(), 143);
        assert_eq!(Stop::Hangup.exit_code(), 129);
        for s in Stop::ALL {
            assert_eq!(Stop::of(s.number()), Some(s));
        }
        assert_eq!(Stop::of(libc::SIGQUIT), None);
    }

    #[test]
    fn an_ignored_signal_reads_as_ignored() {
        // SIGUSR2 is nobody's here: set to ignore, read back, then restored.
        unsafe {
            let before = libc::signal(libc::SIGUSR2, libc::SIG_IGN);
            assert!(ignored(libc::SIGUSR2));
            libc::signal(libc::SIGUSR2, libc::SIG_DFL);
            assert!(!ignored(libc::SIGUSR2));
            libc::signal(libc::SIGUSR2, before);
        }
    }
}
