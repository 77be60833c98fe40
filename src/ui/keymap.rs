//! The one keymap table: it dispatches keys, draws the bottom legend and fills the `?` help,
//! so that the three never disagree.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Quit,
    Help,
    Pause,
    Step,
    NextEpisode,
    Restart,
    /// Switch to bundled map 0..4 (env1–env4, random20).
    Map(usize),
    Marker,
    Beams,
    Trails,
    Faster,
    Slower,
    Mode,
    Save,
    Load,
    Field,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    Char(char),
    Esc,
    CtrlC,
}

pub struct Binding {
    pub keys: &'static [Key],
    /// How the legend and the help name the keys.
    pub label: &'static str,
    /// One or two words for the legend.
    pub short: &'static str,
    pub help: &'static str,
    pub action: Action,
}

use Key::*;

pub const KEYMAP: &[Binding] = &[
    Binding {
        keys: &[Char('q'), Esc, CtrlC],
        label: "q",
        short: "quit",
        help: "quit (also Esc, Ctrl-C)",
        action: Action::Quit,
    },
    Binding {
        keys: &[Char('?')],
        label: "?",
        short: "help",
        help: "show or hide this help",
        action: Action::Help,
    },
    Binding {
        keys: &[Char(' ')],
        label: "space",
        short: "pause",
        help: "pause or resume",
        action: Action::Pause,
    },
    Binding {
        keys: &[Char('.')],
        label: ".",
        short: "step",
        help: "one step (pauses)",
        action: Action::Step,
    },
    Binding {
        keys: &[Char('n')],
        label: "n",
        short: "next",
        help: "next episode",
        action: Action::NextEpisode,
    },
    Binding {
        keys: &[Char('r')],
        label: "r",
        short: "retry",
        help: "restart the episode (eval)",
        action: Action::Restart,
    },
    Binding {
        keys: &[Char('1')],
        label: "1-5",
        short: "map",
        help: "Env-1 … Env-4, random20",
        action: Action::Map(0),
    },
    Binding {
        keys: &[Char('2')],
        label: "",
        short: "",
        help: "",
        action: Action::Map(1),
    },
    Binding {
        keys: &[Char('3')],
        label: "",
        short: "",
        help: "",
        action: Action::Map(2),
    },
    Binding {
        keys: &[Char('4')],
        label: "",
        short: "",
        help: "",
        action: Action::Map(3),
    },
    Binding {
        keys: &[Char('5')],
        label: "",
        short: "",
        help: "",
        action: Action::Map(4),
    },
    Binding {
        keys: &[Char('m')],
        label: "m",
        short: "style",
        help: "cycle Braille / HalfBlock / Block",
        action: Action::Marker,
    },
    Binding {
        keys: &[Char('b')],
        label: "b",
        short: "beams",
        help: "show or hide the laser beams",
        action: Action::Beams,
    },
    Binding {
        keys: &[Char('t')],
        label: "t",
        short: "trails",
        help: "show or hide earlier trails",
        action: Action::Trails,
    },
    Binding {
        keys: &[Char('+'), Char('=')],
        label: "+/-",
        short: "speed",
        help: "faster / slower (1x, 2x, 10x, 100x, max)",
        action: Action::Faster,
    },
    Binding {
        keys: &[Char('-')],
        label: "",
        short: "",
        help: "",
        action: Action::Slower,
    },
    Binding {
        keys: &[Char('v')],
        label: "v",
        short: "field",
        help: "the network's view: steering, then Q (training), then off",
        action: Action::Field,
    },
    Binding {
        keys: &[Char('e')],
        label: "e",
        short: "mode",
        help: "toggle training and evaluation",
        action: Action::Mode,
    },
    Binding {
        keys: &[Char('s')],
        label: "s",
        short: "save",
        help: "save the policy to policies/",
        action: Action::Save,
    },
    Binding {
        keys: &[Char('l')],
        label: "l",
        short: "load",
        help: "load a policy from policies/",
        action: Action::Load,
    },
];

fn matches(k: Key, e: &KeyEvent) -> bool {
    match k {
        Char(c) => e.code == KeyCode::Char(c) && !e.modifiers.contains(KeyModifiers::CONTROL),
        Esc => e.code == KeyCode::Esc,
        CtrlC => e.code == KeyCode::Char('c') && e.modifiers.contains(KeyModifiers::CONTROL),
    }
}

pub fn action_for(e: &KeyEvent) -> Option<Action> {
    KEYMAP
        .iter()
        .find(|b| b.keys.iter().any(|k| matches(*k, e)))
        .map(|b| b.action)
}

/// The bindings the legend and the help show (the others share a row with them).
pub fn shown() -> impl Iterator<Item = &'static Binding> {
    KEYMAP.iter().filter(|b| !b.label.is_empty())
}

/// The one-line legend (`key:word` entries), cut to `width` at a whole entry.
pub fn legend(width: usize) -> String {
    // The widest form that fits whole: every key with its word, with a short word, or the
    // keys alone (the words are in `?`).
    let tiers: [&dyn Fn(&Binding) -> String; 3] = [
        &|b| format!("{}:{}", b.label, b.short),
        &|b| format!("{}:{}", tiny_label(b.label), tiny(b.short)),
        &|b| tiny_label(b.label).to_string(),
    ];
    for (i, form) in tiers.iter().enumerate() {
        let mut s = shown().map(form).collect::<Vec<_>>().join(" ");
        if i == 2 {
            s.push_str("  ?:help");
        }
        if s.chars().count() <= width {
            return s;
        }
    }
    // Narrower than any session allows: what fits of the keys.
    tiers[2](&KEYMAP[0]).chars().take(width).collect()
}

fn tiny_label(label: &'static str) -> &'static str {
    if label == "space" { "spc" } else { label }
}

/// At most four letters of a legend word.
fn tiny(word: &'static str) -> &'static str {
    match word {
        "help" => "hlp",
        "pause" => "run",
        "step" => "stp",
        "next" => "nxt",
        "retry" => "rst",
        "style" => "sty",
        "trails" => "trl",
        "speed" => "spd",
        "field" => "fld",
        w => &w[..w.len().min(4)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(c: char) -> KeyEvent {
        KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)
    }

    #[test]
    fn every_required_key_dispatches() {
        for (c, a) in [
            ('q', Action::Quit),
            ('?', Action::Help),
            (' ', Action::Pause),
            ('.', Action::Step),
            ('n', Action::NextEpisode),
            ('r', Action::Restart),
            ('1', Action::Map(0)),
            ('5', Action::Map(4)),
            ('m', Action::Marker),
            ('b', Action::Beams),
            ('t', Action::Trails),
            ('+', Action::Faster),
            ('-', Action::Slower),
            ('e', Action::Mode),
            ('s', Action::Save),
            ('l', Action::Load),
        ] {
            assert_eq!(action_for(&key(c)), Some(a), "{c:?}");
        }
        assert_eq!(
            action_for(&KeyEvent::new(KeyCode::Esc, KeyModifiers::NONE)),
            Some(Action::Quit)
        );
        assert_eq!(
            action_for(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)),
            Some(Action::Quit)
        );
        assert_eq!(action_for(&key('c')), None);
        assert_eq!(action_for(&key('x')), None);
    }

    #[test]
    fn legend_comes_from_the_table_and_fits() {
        let l = legend(200);
        for b in shown() {
            assert!(l.contains(&format!("{}:{}", b.label, b.short)), "{l}");
        }
        // The whole legend fits the 120-column screen the smoke test uses.
        assert_eq!(legend(120), l);
        // Narrower screens get every key, with shorter words or none (never a cut legend).
        for w in [100, 80, 60] {
            let l = legend(w);
            assert!(l.chars().count() <= w, "{w}: {l}");
            for b in shown() {
                assert!(
                    l.contains(tiny_label(b.label)),
                    "{w}: {l} lacks {}",
                    b.label
                );
            }
            assert!(l.contains("l"), "{w}: {l}");
        }
        assert!(
            legend(100).contains("e:mode s:save l:load"),
            "{}",
            legend(100)
        );
        assert!(legend(80).ends_with("?:help"), "{}", legend(80));
        assert!(legend(10).chars().count() <= 10);
    }
}
