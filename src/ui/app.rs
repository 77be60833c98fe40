//! The session's state and its update logic, free of any terminal: messages in, worker
//! commands out. Rendering reads it (`view`), never changes it.

use super::keymap::{Action, action_for};
use super::line_edit::LineEdit;
use crate::worker::{Command, Report, Snapshot, Speed, bundled_map};
use crossterm::event::{
    KeyCode, KeyEvent, KeyEventKind, KeyModifiers, MouseButton, MouseEvent, MouseEventKind,
};
use ratatui::layout::Rect;
use ratatui::symbols::Marker;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub enum Overlay {
    None,
    Help,
    /// Naming the policy to save.
    Save {
        input: LineEdit,
    },
    /// Choosing a policy to load.
    Load {
        items: Vec<String>,
        /// A line on each item: actor, episodes, selection result.
        about: Vec<String>,
        selected: usize,
    },
    /// The name chosen to save under exists: overwrite it?
    ConfirmOverwrite {
        name: String,
    },
}

#[derive(Debug)]
pub enum Msg {
    Key(KeyEvent),
    Mouse(MouseEvent),
    Resize(u16, u16),
    Snapshot(Box<Snapshot>),
    Report(Report),
}

pub const MARKERS: [Marker; 3] = [Marker::Braille, Marker::HalfBlock, Marker::Block];

pub fn marker_name(m: Marker) -> &'static str {
    match m {
        Marker::Braille => "Braille",
        Marker::HalfBlock => "HalfBlock",
        Marker::Block => "Block",
        _ => "other",
    }
}

/// A policy name's length limit in bytes: with `.safetensors` it stays far inside a file
/// name's 255.
pub const SAVE_NAME_BYTES: usize = 64;

/// Seconds a status message stays (an error twice as long).
pub const MESSAGE_SECONDS: f64 = 5.0;

#[derive(Debug)]
pub struct App {
    pub snapshot: Option<Snapshot>,
    pub marker: Marker,
    pub show_beams: bool,
    pub show_trails: bool,
    pub overlay: Overlay,
    /// The last message and whether it is an error.
    pub message: Option<(String, bool)>,
    /// When `message` was set: it expires after [`MESSAGE_SECONDS`] (errors twice that).
    pub message_at: Option<Instant>,
    /// The speed the session asked for last (the worker's, until a key changes it): keys
    /// pressed faster than snapshots arrive each count.
    pub speed: Option<Speed>,
    pub quit: bool,
    /// The worker stopped: the message, shown until a key is pressed.
    pub fatal: Option<String>,
    pub mouse: bool,
    pub color: bool,
    pub size: (u16, u16),
    pub policies_dir: PathBuf,
    /// Local time label for default save names (injected so tests are stable).
    pub clock: fn() -> String,
}

/// `YYYYmmdd-HHMM` in UTC, for default save names.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}{m:02}{d:02}-{:02}{:02}", rem / 3600, rem % 3600 / 60)
}

impl App {
    pub fn new(policies_dir: PathBuf, mouse: bool, color: bool) -> App {
        App {
            snapshot: None,
            marker: Marker::Braille,
            show_beams: true,
            show_trails: true,
            overlay: Overlay::None,
            message: None,
            message_at: None,
            speed: None,
            quit: false,
            fatal: None,
            mouse,
            color,
            size: (0, 0),
            policies_dir,
            clock: utc_stamp,
        }
    }

    fn default_save_name(&self) -> String {
        let mut map = self.snapshot.as_ref().map_or("policy".to_string(), |s| {
            s.map_name.to_lowercase().replace(['-', ' '], "")
        });
        let time = (self.clock)();
        // Within the field's limit, so Enter never takes a name the field could not type.
        let room = SAVE_NAME_BYTES.saturating_sub(time.len() + 1);
        while map.len() > room {
            map.pop();
        }
        format!("{map}-{time}")
    }

    /// Handles one message; returns the commands for the worker.
    pub fn update(&mut self, msg: Msg) -> Vec<Command> {
        let before = self.message.clone();
        let commands = self.handle(msg);
        if self.message != before {
            self.message_at = self.message.as_ref().map(|_| Instant::now());
        }
        commands
    }

    /// Clears a message that has been shown long enough; true when it did (the screen needs
    /// drawing).
    pub fn expire_message(&mut self, now: Instant) -> bool {
        let Some((at, (_, error))) = self.message_at.zip(self.message.as_ref()) else {
            return false;
        };
        let keep = MESSAGE_SECONDS * if *error { 2.0 } else { 1.0 };
        if now.duration_since(at).as_secs_f64() < keep {
            return false;
        }
        self.message = None;
        self.message_at = None;
        true
    }

    fn handle(&mut self, msg: Msg) -> Vec<Command> {
        match msg {
            Msg::Snapshot(s) => {
                self.speed.get_or_insert(s.speed);
                self.snapshot = Some(*s);
                vec![]
            }
            Msg::Resize(w, h) => {
                self.size = (w, h);
                vec![]
            }
            Msg::Report(r) => {
                match r {
                    Report::Info(m) => self.message = Some((m, false)),
                    Report::Error(m) => self.message = Some((m, true)),
                    Report::Saved(p) => {
                        self.message = Some((format!("saved {}", p.display()), false))
                    }
                    Report::Loaded(n) => {
                        self.message = Some((format!("loaded {n}: evaluating it"), false))
                    }
                    Report::Fatal(m) => self.fatal = Some(m),
                }
                vec![]
            }
            Msg::Key(k) => self.key(k),
            Msg::Mouse(m) => self.click(m),
        }
    }

    fn key(&mut self, k: KeyEvent) -> Vec<Command> {
        if k.kind != KeyEventKind::Press {
            return vec![];
        }
        if self.fatal.is_some() {
            self.quit = true;
            return vec![Command::Quit];
        }
        if k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL) {
            // Ctrl-C quits from anywhere: prompts (where it typed a `c`), lists, the help.
            self.quit = true;
            return vec![Command::Quit];
        }
        match &mut self.overlay {
            Overlay::Save { input } => {
                match k.code {
                    KeyCode::Enter => {
                        // `exp4.safetensors` means the policy `exp4`, not `exp4.safetensors.safetensors`.
                        let trimmed = input.text().trim();
                        let name = trimmed
                            .strip_suffix(".safetensors")
                            .unwrap_or(trimmed)
                            .to_string();
                        if name.is_empty() {
                            self.overlay = Overlay::None;
                            self.message = Some(("save cancelled: empty name".into(), true));
                            return vec![];
                        }
                        // Refused with the reason, the prompt kept open with the text to mend.
                        let why = if name.contains('/')
                            || name.contains('\\')
                            || name.starts_with('.')
                        {
                            Some("a name, not a path")
                        } else if name.starts_with('-') {
                            Some("a leading `-` would read as a flag to --policy")
                        } else if name.contains(".ckpt") {
                            Some("`.ckpt` marks a run's checkpoint, which the load list leaves out")
                        } else {
                            None
                        };
                        if let Some(why) = why {
                            self.message = Some((format!("`{name}`: {why}"), true));
                            return vec![];
                        }
                        if crate::fsio::with_suffix(&self.policies_dir.join(&name), ".safetensors")
                            .exists()
                        {
                            self.overlay = Overlay::ConfirmOverwrite { name };
                            return vec![];
                        }
                        self.overlay = Overlay::None;
                        return vec![Command::Save(name)];
                    }
                    KeyCode::Esc => self.overlay = Overlay::None,
                    _ => {
                        input.edit(&k, SAVE_NAME_BYTES);
                    }
                }
                return vec![];
            }
            Overlay::Load {
                items, selected, ..
            } => {
                match k.code {
                    KeyCode::Enter => {
                        let chosen = items.get(*selected).cloned();
                        self.overlay = Overlay::None;
                        return chosen.map(Command::Load).into_iter().collect();
                    }
                    KeyCode::Esc | KeyCode::Char('q') => self.overlay = Overlay::None,
                    KeyCode::Up | KeyCode::Char('k') => *selected = selected.saturating_sub(1),
                    KeyCode::Down | KeyCode::Char('j') => {
                        *selected = (*selected + 1).min(items.len().saturating_sub(1))
                    }
                    _ => {}
                }
                return vec![];
            }
            Overlay::ConfirmOverwrite { name } => {
                let name = name.clone();
                if k.code == KeyCode::Char('y') {
                    self.overlay = Overlay::None;
                    return vec![Command::Save(name)];
                }
                // Anything else goes back to the prompt, the name kept to edit.
                self.overlay = Overlay::Save { input: name.into() };
                return vec![];
            }
            Overlay::Help => {
                // Any key closes the help without acting (the overlay says so: `q` or Esc
                // there must not quit).
                self.overlay = Overlay::None;
                return vec![];
            }
            Overlay::None => {}
        }
        let Some(action) = action_for(&k) else {
            return vec![];
        };
        let speed = self
            .speed
            .or(self.snapshot.as_ref().map(|s| s.speed))
            .unwrap_or(Speed::RealTime);
        match action {
            Action::Quit => {
                self.quit = true;
                vec![Command::Quit]
            }
            Action::Help => {
                self.overlay = Overlay::Help;
                vec![]
            }
            Action::Pause => vec![Command::TogglePause],
            Action::Step => vec![Command::Step],
            Action::NextEpisode => vec![Command::NextEpisode],
            Action::Restart => vec![Command::RestartEpisode],
            Action::Map(i) => bundled_map(i)
                .map(|m| Command::SetMap(m.into()))
                .into_iter()
                .collect(),
            Action::Marker => {
                let i = MARKERS.iter().position(|m| *m == self.marker).unwrap_or(0);
                self.marker = MARKERS[(i + 1) % MARKERS.len()];
                vec![]
            }
            Action::Beams => {
                self.show_beams = !self.show_beams;
                vec![]
            }
            Action::Trails => {
                self.show_trails = !self.show_trails;
                vec![]
            }
            Action::Faster => {
                self.speed = Some(speed.faster());
                vec![Command::SetSpeed(speed.faster())]
            }
            Action::Slower => {
                self.speed = Some(speed.slower());
                vec![Command::SetSpeed(speed.slower())]
            }
            Action::Mode => vec![Command::ToggleMode],
            Action::Save => {
                self.overlay = Overlay::Save {
                    input: self.default_save_name().into(),
                };
                vec![]
            }
            Action::Field => vec![Command::CycleField],
            Action::Load => {
                let items = crate::policy::list(&self.policies_dir);
                if items.is_empty() {
                    self.message = Some((
                        format!("no policies in {}", self.policies_dir.display()),
                        true,
                    ));
                } else {
                    let about = items
                        .iter()
                        .map(|n| crate::policy::about(&self.policies_dir, n))
                        .collect();
                    self.overlay = Overlay::Load {
                        items,
                        about,
                        selected: 0,
                    };
                }
                vec![]
            }
        }
    }

    /// Left click places the target, right click the start (with `--mouse`).
    fn click(&mut self, m: MouseEvent) -> Vec<Command> {
        if !self.mouse || self.overlay != Overlay::None {
            return vec![];
        }
        let MouseEventKind::Down(button) = m.kind else {
            return vec![];
        };
        let Some(s) = &self.snapshot else {
            return vec![];
        };
        let area = super::view::layout(Rect::new(0, 0, self.size.0, self.size.1));
        let Some(p) = super::view::cell_to_map(area.map_inner, s.map_size, m.column, m.row) else {
            return vec![];
        };
        match button {
            MouseButton::Left => vec![Command::PlaceTarget(p[0], p[1])],
            MouseButton::Right => vec![Command::PlaceStart(p[0], p[1])],
            MouseButton::Middle => vec![],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::worker::{Mode, Snapshot};
    use crossterm::event::{KeyEventState, KeyModifiers, MouseButton};

    pub fn snapshot() -> Snapshot {
        Snapshot {
            mode: Mode::Eval,
            paused: false,
            speed: Speed::RealTime,
            map_name: "Env-1".into(),
            map_size: [800.0, 800.0],
            obstacles: vec![],
            pose: [400.0, 400.0, 0.0],
            agent_size: [20.0, 10.0],
            start: [300.0, 300.0, 0.0],
            target: [600.0, 600.0],
            reach_radius: 20.0,
            beams: vec![],
            trail: vec![],
            old_trails: vec![],
            controller: "apf".into(),
            episode: 0,
            step: 0,
            ret: 0.0,
            steps_per_second: Some(0.0),
            train: None,
            history: Default::default(),
            field: None,
        }
    }

    fn app() -> App {
        let mut a = App::new(PathBuf::from("/nonexistent-navtui-policies"), true, false);
        a.clock = || "20261212-0600".to_string();
        a.update(Msg::Resize(120, 40));
        a.update(Msg::Snapshot(Box::new(snapshot())));
        a
    }

    fn press(a: &mut App, code: KeyCode) -> Vec<Command> {
        a.update(Msg::Key(KeyEvent::new(code, KeyModifiers::NONE)))
    }

    #[test]
    fn keys_become_worker_commands() {
        let mut a = app();
        assert_eq!(
            press(&mut a, KeyCode::Char(' ')),
            vec![Command::TogglePause]
        );
        assert_eq!(press(&mut a, KeyCode::Char('.')), vec![Command::Step]);
        assert_eq!(
            press(&mut a, KeyCode::Char('n')),
            vec![Command::NextEpisode]
        );
        assert_eq!(
            press(&mut a, KeyCode::Char('r')),
            vec![Command::RestartEpisode]
        );
        assert_eq!(
            press(&mut a, KeyCode::Char('2')),
            vec![Command::SetMap("env2".into())]
        );
        assert_eq!(
            press(&mut a, KeyCode::Char('5')),
            vec![Command::SetMap("random20".into())]
        );
        assert_eq!(
            press(&mut a, KeyCode::Char('+')),
            vec![Command::SetSpeed(Speed::X2)]
        );
        assert_eq!(
            press(&mut a, KeyCode::Char('-')),
            vec![Command::SetSpeed(Speed::RealTime)]
        );
        assert_eq!(press(&mut a, KeyCode::Char('e')), vec![Command::ToggleMode]);
        assert!(!a.quit);
        assert_eq!(press(&mut a, KeyCode::Char('q')), vec![Command::Quit]);
        assert!(a.quit);
    }

    #[test]
    fn key_releases_are_ignored() {
        let mut a = app();
        let mut k = KeyEvent::new(KeyCode::Char(' '), KeyModifiers::NONE);
        k.kind = KeyEventKind::Release;
        k.state = KeyEventState::NONE;
        assert!(a.update(Msg::Key(k)).is_empty());
    }

    #[test]
    fn view_toggles_stay_in_the_ui() {
        let mut a = app();
        assert!(press(&mut a, KeyCode::Char('m')).is_empty());
        assert_eq!(a.marker, Marker::HalfBlock);
        press(&mut a, KeyCode::Char('m'));
        press(&mut a, KeyCode::Char('m'));
        assert_eq!(a.marker, Marker::Braille);
        press(&mut a, KeyCode::Char('b'));
        press(&mut a, KeyCode::Char('t'));
        assert!(!a.show_beams && !a.show_trails);
        press(&mut a, KeyCode::Char('?'));
        assert_eq!(a.overlay, Overlay::Help);
        // Any key closes the help without acting, `q` and Esc included.
        assert!(press(&mut a, KeyCode::Char(' ')).is_empty());
        assert_eq!(a.overlay, Overlay::None);
        for quit_key in [KeyCode::Esc, KeyCode::Char('q')] {
            press(&mut a, KeyCode::Char('?'));
            assert!(press(&mut a, quit_key).is_empty());
            assert!(!a.quit, "{quit_key:?} after ? quit the session");
            assert_eq!(a.overlay, Overlay::None);
        }
    }

    #[test]
    fn a_long_map_name_is_cut_to_the_field_s_limit_in_the_default_name() {
        let mut a = app();
        let mut s = snapshot();
        s.map_name = "Ünïcode ".repeat(12);
        a.update(Msg::Snapshot(Box::new(s)));
        press(&mut a, KeyCode::Char('s'));
        let Overlay::Save { input } = &a.overlay else {
            panic!("no prompt")
        };
        let name = input.text();
        assert!(name.len() <= SAVE_NAME_BYTES, "{name}");
        assert!(
            name.starts_with("ünïcode") && name.ends_with("-20261212-0600"),
            "{name}"
        );
    }

    #[test]
    fn save_prompts_with_a_default_name() {
        let mut a = app();
        press(&mut a, KeyCode::Char('s'));
        assert_eq!(
            a.overlay,
            Overlay::Save {
                input: "env1-20261212-0600".into()
            }
        );
        // Typing goes into the name, not to the keymap; the keys edit where the cursor is.
        press(&mut a, KeyCode::Home);
        press(&mut a, KeyCode::Right);
        press(&mut a, KeyCode::Backspace);
        press(&mut a, KeyCode::Char('E'));
        press(&mut a, KeyCode::End);
        for _ in 0..13 {
            press(&mut a, KeyCode::Backspace);
        }
        assert!(press(&mut a, KeyCode::Char('q')).is_empty());
        assert!(!a.quit);
        assert_eq!(
            press(&mut a, KeyCode::Enter),
            vec![Command::Save("Env1-q".into())]
        );
        press(&mut a, KeyCode::Char('s'));
        assert!(press(&mut a, KeyCode::Esc).is_empty());
        assert_eq!(a.overlay, Overlay::None);
        assert!(!a.quit);
        // A path is refused in the UI, and the prompt stays open with the text.
        a.overlay = Overlay::Save {
            input: "../x".into(),
        };
        assert!(press(&mut a, KeyCode::Enter).is_empty());
        assert!(a.message.as_ref().unwrap().1);
        assert_eq!(
            a.overlay,
            Overlay::Save {
                input: "../x".into()
            }
        );
        a.overlay = Overlay::Save {
            input: "-dash".into(),
        };
        assert!(press(&mut a, KeyCode::Enter).is_empty());
        assert!(a.message.as_ref().unwrap().0.contains("leading `-`"));
        a.overlay = Overlay::Save {
            input: "z.ckpt".into(),
        };
        assert!(press(&mut a, KeyCode::Enter).is_empty());
        assert!(a.message.as_ref().unwrap().0.contains("checkpoint"));
        // A typed suffix is the stem.
        a.overlay = Overlay::Save {
            input: "exp4.safetensors".into(),
        };
        assert_eq!(
            press(&mut a, KeyCode::Enter),
            vec![Command::Save("exp4".into())]
        );
        // Saving over an existing policy asks first; anything but `y` returns to the prompt.
        a.policies_dir =
            std::env::temp_dir().join(format!("navtui-app-overwrite-{}", std::process::id()));
        std::fs::create_dir_all(&a.policies_dir).unwrap();
        let existing = a.policies_dir.join("taken.safetensors");
        std::fs::write(&existing, b"x").unwrap();
        a.overlay = Overlay::Save {
            input: "taken".into(),
        };
        assert!(press(&mut a, KeyCode::Enter).is_empty());
        assert_eq!(
            a.overlay,
            Overlay::ConfirmOverwrite {
                name: "taken".into()
            }
        );
        assert!(press(&mut a, KeyCode::Char('n')).is_empty());
        assert_eq!(
            a.overlay,
            Overlay::Save {
                input: "taken".into()
            }
        );
        press(&mut a, KeyCode::Enter);
        assert_eq!(
            press(&mut a, KeyCode::Char('y')),
            vec![Command::Save("taken".into())]
        );
        std::fs::remove_dir_all(&a.policies_dir).unwrap();
        // Ctrl-C quits from the prompt instead of typing a `c`.
        press(&mut a, KeyCode::Char('s'));
        let quit = a.update(Msg::Key(KeyEvent::new(
            KeyCode::Char('c'),
            KeyModifiers::CONTROL,
        )));
        assert_eq!(quit, vec![Command::Quit]);
        assert!(a.quit);
    }

    #[test]
    fn load_lists_policies_or_says_there_are_none() {
        let mut a = app();
        press(&mut a, KeyCode::Char('l'));
        assert_eq!(a.overlay, Overlay::None);
        assert!(a.message.as_ref().unwrap().0.contains("no policies"));
        a.overlay = Overlay::Load {
            items: vec!["a".into(), "b".into()],
            about: vec![String::new(); 2],
            selected: 0,
        };
        press(&mut a, KeyCode::Down);
        press(&mut a, KeyCode::Down);
        assert_eq!(
            press(&mut a, KeyCode::Enter),
            vec![Command::Load("b".into())]
        );
        // Ctrl-C in the list quits (it did nothing).
        a.overlay = Overlay::Load {
            items: vec!["a".into()],
            about: vec![String::new()],
            selected: 0,
        };
        let quit = a.update(Msg::Key(KeyEvent::new(
            KeyCode::Char('c'),
            KeyModifiers::CONTROL,
        )));
        assert_eq!(quit, vec![Command::Quit]);
    }

    #[test]
    fn clicks_place_target_and_start_on_the_map() {
        let mut a = app();
        let areas = super::super::view::layout(Rect::new(0, 0, 120, 40));
        let inner = areas.map_inner;
        let click = |button, col, row| MouseEvent {
            kind: MouseEventKind::Down(button),
            column: col,
            row,
            modifiers: KeyModifiers::NONE,
        };
        // The inner canvas's top-left cell is near the map's top-left corner.
        let c = a.update(Msg::Mouse(click(MouseButton::Left, inner.x, inner.y)));
        let [Command::PlaceTarget(x, y)] = c[..] else {
            panic!("{c:?}")
        };
        assert!(x < 800.0 / f64::from(inner.width) && y > 800.0 - 800.0 / f64::from(inner.height));
        let c = a.update(Msg::Mouse(click(
            MouseButton::Right,
            inner.x + inner.width / 2,
            inner.y + inner.height / 2,
        )));
        let [Command::PlaceStart(x, y)] = c[..] else {
            panic!("{c:?}")
        };
        assert!(
            (x - 400.0).abs() < 20.0 && (y - 400.0).abs() < 30.0,
            "{x} {y}"
        );
        // Outside the map, nothing.
        assert!(
            a.update(Msg::Mouse(click(MouseButton::Left, 119, 0)))
                .is_empty()
        );
        // Without --mouse, nothing.
        a.mouse = false;
        assert!(
            a.update(Msg::Mouse(click(MouseButton::Left, inner.x, inner.y)))
                .is_empty()
        );
    }

    #[test]
    fn a_fatal_report_waits_for_a_key_then_quits() {
        let mut a = app();
        a.update(Msg::Report(Report::Fatal("boom".into())));
        assert_eq!(a.fatal.as_deref(), Some("boom"));
        assert_eq!(press(&mut a, KeyCode::Char('x')), vec![Command::Quit]);
        assert!(a.quit);
    }

    #[test]
    fn default_stamp_is_a_date() {
        let s = utc_stamp();
        assert_eq!(s.len(), 13);
        assert!(s.starts_with("20"));
    }
}
