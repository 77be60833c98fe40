//! The interactive session: terminal setup and teardown, and the event loop joining input,
//! the worker's reports and its latest snapshot. Knows nothing of the simulator or of
//! gradients: it sees `worker::Snapshot`s only.

pub mod app;
pub mod keymap;
pub mod line_edit;
pub mod view;

use crate::worker::{self, Command, WorkerConfig};
use app::{App, Msg};
use crossterm::event::{self, DisableMouseCapture, EnableMouseCapture, Event as TermEvent};
use crossterm::execute;
use crossterm::terminal::{
    EnterAlternateScreen, LeaveAlternateScreen, disable_raw_mode, enable_raw_mode,
};
use ratatui::Terminal;
use ratatui::backend::CrosstermBackend;
use std::io::Stdout;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// UI frames are drawn at most this often (30 per second).
const FRAME: Duration = Duration::from_millis(33);

fn restore_terminal() {
    let _ = disable_raw_mode();
    let _ = execute!(
        std::io::stdout(),
        DisableMouseCapture,
        LeaveAlternateScreen,
        crossterm::cursor::Show
    );
}

/// Puts the terminal back on drop, so an early return or a panic unwinding through the loop
/// never leaves it in raw mode.
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        restore_terminal();
    }
}

fn setup(mouse: bool) -> anyhow::Result<(TerminalGuard, Terminal<CrosstermBackend<Stdout>>)> {
    // Restore before the panic message prints, or it lands in the alternate screen.
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        restore_terminal();
        previous(info);
    }));
    enable_raw_mode()?;
    let guard = TerminalGuard;
    let mut out = std::io::stdout();
    execute!(out, EnterAlternateScreen)?;
    if mouse {
        execute!(out, EnableMouseCapture)?;
    }
    let terminal = Terminal::new(CrosstermBackend::new(out))?;
    Ok((guard, terminal))
}

/// Whether the terminal the session reads has hung up (its window closed, its ssh link
/// dropped) while the process lives on: started under `nohup`, or its SIGHUP gone elsewhere.
fn terminal_gone() -> bool {
    // Standard input: what crossterm reads (main has checked it is a terminal; once hung up,
    // isatty says it is not).
    let mut p = libc::pollfd {
        fd: libc::STDIN_FILENO,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd and a zero timeout: reads the descriptor's state, waits for
    // nothing.
    let n = unsafe { libc::poll(&mut p, 1, 0) };
    n == 1 && p.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0
}

/// What the session says when its terminal hung up under it.
const HUNG_UP: &str = "the terminal hung up; the session ended";

/// Ends the session if its terminal hangs up with no SIGHUP to say so. crossterm's reader
/// then loops on the dead terminal (its read loop takes neither end-of-file nor EIO for an
/// answer) at half a core for as long as the process lives, and the event loop, inside it,
/// never gets control back: so the end comes from this thread.
fn watch_terminal(hung_up: Arc<AtomicBool>, restored: Arc<AtomicBool>) -> anyhow::Result<()> {
    std::thread::Builder::new()
        .name("terminal".into())
        .spawn(move || {
            while !restored.load(Ordering::SeqCst) {
                if terminal_gone() {
                    hung_up.store(true, Ordering::SeqCst);
                    std::thread::sleep(Duration::from_millis(500));
                    if !restored.load(Ordering::SeqCst) {
                        // With its SIGHUP, the status names the signal, as ever.
                        let code = match crate::signals::received() {
                            Some(stop) => stop.exit_code(),
                            None => {
                                crate::say!("navtui: {HUNG_UP}");
                                1
                            }
                        };
                        std::process::exit(code);
                    }
                    return;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })?;
    Ok(())
}

/// Runs the session until the user quits. An error the worker hit is returned after the
/// terminal is restored.
pub fn run(w: WorkerConfig, mouse: bool) -> anyhow::Result<()> {
    let color = std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    let mut app = App::new(w.policies_dir.clone(), mouse, color);
    let handle = worker::spawn(w)?;
    // SIGTERM or SIGHUP (or a SIGINT from `kill`: in raw mode Ctrl-C is a key) quits as `q`
    // does, so the terminal is put back; the process's status then names the signal. A
    // signal once the terminal is back (the worker finishing a step), or a second one,
    // exits at once, putting the terminal back itself should the loop not have yet.
    let signalled = Arc::new(AtomicBool::new(false));
    let restored = Arc::new(AtomicBool::new(false));
    let (raise, back) = (Arc::clone(&signalled), Arc::clone(&restored));
    let exit_now = || {
        restore_terminal();
        std::process::exit(crate::signals::exit_code());
    };
    crate::signals::watch(move |stop| {
        let again = raise.swap(true, Ordering::SeqCst);
        if back.load(Ordering::SeqCst) || (again && !stop.repeats()) {
            exit_now();
        }
        if again {
            return;
        }
        // On a terminal that has gone (SIGHUP), crossterm's read spins inside its poll and
        // the loop never sees the flag; the session ends anyway, as the signal's default
        // would have ended it.
        let back = Arc::clone(&back);
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs(2));
            if !back.load(Ordering::SeqCst) {
                exit_now();
            }
        });
    })?;
    let (guard, mut terminal) = setup(mouse)?;
    let hung_up = Arc::new(AtomicBool::new(false));
    watch_terminal(Arc::clone(&hung_up), Arc::clone(&restored))?;
    let looped = event_loop(&mut app, &mut terminal, &handle, &|| {
        signalled.load(Ordering::SeqCst) || hung_up.load(Ordering::SeqCst)
    });
    // The terminal first: the worker may be in the middle of a selection's evaluation. The
    // hang-up is asked of the terminal too: the kernel marks it before its SIGHUP arrives,
    // which may end the loop before the watching thread has looked.
    let gone = hung_up.load(Ordering::SeqCst) || terminal_gone();
    // Never dropped: ratatui's drop only shows the cursor, which the guard does too, and on a
    // terminal that hangs up meanwhile it reports failing on the dead stderr, where eprintln!
    // panics.
    std::mem::forget(terminal);
    drop(guard);
    restored.store(true, Ordering::SeqCst);
    let _ = handle.commands.send(Command::Quit);
    let busy = Instant::now() + Duration::from_millis(300);
    while !handle.thread.is_finished() && Instant::now() < busy {
        std::thread::sleep(Duration::from_millis(10));
    }
    if !handle.thread.is_finished() {
        use crate::signals::{Stop, heeded};
        let how = if heeded(Stop::Interrupt) {
            "; Ctrl-C stops it at once"
        } else if heeded(Stop::Terminate) {
            "; SIGTERM stops it at once"
        } else {
            ""
        };
        crate::say!(
            "navtui: the worker is finishing its step (a selection's evaluation takes a while){how}"
        );
    }
    let _ = handle.thread.join();
    // A terminal that went is why drawing or reading failed, if it did: said as such.
    let hung_up = gone && crate::signals::received().is_none();
    match looped {
        Ok(Some(fatal)) => Err(anyhow::anyhow!("{fatal}")),
        Ok(None) | Err(_) if hung_up => Err(anyhow::anyhow!("{HUNG_UP}")),
        Ok(None) => Ok(()),
        Err(_) if gone => Ok(()),
        Err(e) => Err(e),
    }
}

/// Reads keys, the worker's reports and its snapshots, and draws, until the user quits or
/// `ending` says so. Returns the worker's fatal error, if it reported one.
fn event_loop(
    app: &mut App,
    terminal: &mut Terminal<CrosstermBackend<Stdout>>,
    handle: &worker::WorkerHandle,
    ending: &dyn Fn() -> bool,
) -> anyhow::Result<Option<String>> {
    let size = terminal.size()?;
    app.update(Msg::Resize(size.width, size.height));
    let mut last_draw = Instant::now() - FRAME;
    let mut dirty = true;
    let mut fatal = None;
    while !app.quit && !ending() {
        // Until the next frame is due; with nothing to draw, a whole frame (a wait of 0
        // would spin the loop at a core's worth of polls).
        let mut wait = if dirty {
            FRAME.saturating_sub(last_draw.elapsed())
        } else {
            FRAME
        };
        // Every event waiting is handled before the next frame (four quick `+` are four
        // steps of speed, not one per frame).
        while event::poll(wait)? {
            wait = Duration::ZERO;
            let msg = match event::read()? {
                TermEvent::Key(k) => Some(Msg::Key(k)),
                TermEvent::Mouse(m) => Some(Msg::Mouse(m)),
                TermEvent::Resize(w, h) => Some(Msg::Resize(w, h)),
                _ => None,
            };
            if let Some(m) = msg {
                for c in app.update(m) {
                    // A closed channel means the worker is gone; its report says why.
                    let _ = handle.commands.send(c);
                }
                dirty = true;
            }
            // A closed terminal can keep the poll answering at once: the signal it sent
            // (SIGHUP) has to be able to end this loop too.
            if app.quit || ending() {
                break;
            }
        }
        dirty |= app.expire_message(Instant::now());
        while let Ok(r) = handle.reports.try_recv() {
            if let worker::Report::Fatal(m) = &r {
                fatal = Some(m.clone());
            }
            app.update(Msg::Report(r));
            dirty = true;
        }
        if let Some(s) = handle.slot.lock().unwrap_or_else(|e| e.into_inner()).take() {
            app.update(Msg::Snapshot(Box::new(s)));
            dirty = true;
        }
        if dirty && last_draw.elapsed() >= FRAME {
            terminal.draw(|f| view::render(f, app))?;
            last_draw = Instant::now();
            dirty = false;
        }
    }
    Ok(fatal)
}
