//! A one-line text field (the save prompt's name), edited where its cursor is, with the keys
//! a shell line takes: arrows, Home/End, Backspace/Delete, and Ctrl-A/E/U/K.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::text::Span;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LineEdit {
    text: String,
    /// Characters before the cursor (0 ..= the text's character count).
    cursor: usize,
}

impl LineEdit {
    /// The text with the cursor after its end.
    pub fn new(text: impl Into<String>) -> LineEdit {
        let text = text.into();
        let cursor = text.chars().count();
        LineEdit { text, cursor }
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn cursor(&self) -> usize {
        self.cursor
    }

    /// The byte offset of the `i`-th character (the text's length past the last).
    fn byte(&self, i: usize) -> usize {
        self.text
            .char_indices()
            .nth(i)
            .map_or(self.text.len(), |(b, _)| b)
    }

    /// Applies an editing key. A printable character is inserted only while the text stays
    /// within `max_bytes` (a file name's limit is in bytes). Returns false for keys that are
    /// not editing keys (Enter, Esc, ...), which the caller handles; a Ctrl or Alt chord it
    /// does not know is swallowed rather than typed as its letter.
    pub fn edit(&mut self, k: &KeyEvent, max_bytes: usize) -> bool {
        let n = self.text.chars().count();
        let ctrl = k.modifiers.contains(KeyModifiers::CONTROL);
        let alt = k.modifiers.contains(KeyModifiers::ALT);
        match k.code {
            KeyCode::Left => self.cursor = self.cursor.saturating_sub(1),
            KeyCode::Right => self.cursor = (self.cursor + 1).min(n),
            KeyCode::Home => self.cursor = 0,
            KeyCode::End => self.cursor = n,
            KeyCode::Backspace if self.cursor > 0 => {
                let b = self.byte(self.cursor - 1);
                self.text.remove(b);
                self.cursor -= 1;
            }
            KeyCode::Delete if self.cursor < n => {
                let b = self.byte(self.cursor);
                self.text.remove(b);
            }
            KeyCode::Backspace | KeyCode::Delete => {}
            KeyCode::Char('a') if ctrl => self.cursor = 0,
            KeyCode::Char('e') if ctrl => self.cursor = n,
            KeyCode::Char('u') if ctrl => {
                let b = self.byte(self.cursor);
                self.text.replace_range(..b, "");
                self.cursor = 0;
            }
            KeyCode::Char('k') if ctrl => {
                let b = self.byte(self.cursor);
                self.text.truncate(b);
            }
            // AltGr arrives as Ctrl+Alt on some systems: what it types (`@`, `€`) is typed.
            KeyCode::Char(c) if (ctrl || alt) && !(ctrl && alt && !c.is_ascii_alphanumeric()) => {}
            KeyCode::Char(c) if !c.is_control() => {
                if self.text.len() + c.len_utf8() <= max_bytes {
                    let b = self.byte(self.cursor);
                    self.text.insert(b, c);
                    self.cursor += 1;
                }
            }
            _ => return false,
        }
        true
    }

    /// What a field `width` cells wide shows: a run of the text that holds the cursor's
    /// position (the cell after the text when the cursor is at its end), with `…` for a cut
    /// end, and the cursor's index among the shown characters. Widths are display cells, so
    /// a wide (CJK) character takes two.
    pub fn window(&self, width: usize) -> (String, usize) {
        let chars: Vec<char> = self.text.chars().collect();
        // Position i's cells: its character's display width (at least 1), and 1 for the
        // end cell.
        let cell = |i: usize| chars.get(i).map_or(1, |&c| char_width(c).max(1));
        let positions = chars.len() + 1;
        let width = width.max(3);
        let cells = |s: usize, e: usize| {
            usize::from(s > 0) + (s..e).map(cell).sum::<usize>() + usize::from(e < positions)
        };
        // Grow from the cursor: one position of context to its right, then leftwards, then
        // rightwards again, each while the run and its `…` marks fit.
        let (mut s, mut e) = (self.cursor, self.cursor + 1);
        if e < positions && cells(s, e + 1) <= width {
            e += 1;
        }
        while s > 0 && cells(s - 1, e) <= width {
            s -= 1;
        }
        while e < positions && cells(s, e + 1) <= width {
            e += 1;
        }
        let mut shown = String::new();
        if s > 0 {
            shown.push('…');
        }
        shown.extend(&chars[s..e.min(chars.len())]);
        if e < positions {
            shown.push('…');
        }
        (shown, self.cursor - s + usize::from(s > 0))
    }
}

/// Terminal columns `c` takes (a wide character two).
pub fn char_width(c: char) -> usize {
    Span::raw(&*c.encode_utf8(&mut [0; 4])).width()
}

impl From<&str> for LineEdit {
    fn from(s: &str) -> LineEdit {
        LineEdit::new(s)
    }
}

impl From<String> for LineEdit {
    fn from(s: String) -> LineEdit {
        LineEdit::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }
    fn ctrl(c: char) -> KeyEvent {
        KeyEvent::new(KeyCode::Char(c), KeyModifiers::CONTROL)
    }
    fn keys(e: &mut LineEdit, ks: &[KeyEvent]) {
        for k in ks {
            assert!(e.edit(k, 64), "{k:?}");
        }
    }

    #[test]
    fn edits_where_the_cursor_is() {
        let mut e = LineEdit::new("env1-run");
        assert_eq!(e.cursor(), 8);
        keys(&mut e, &[key(KeyCode::Home), key(KeyCode::Right)]);
        keys(&mut e, &[key(KeyCode::Char('X'))]);
        assert_eq!((e.text(), e.cursor()), ("eXnv1-run", 2));
        keys(&mut e, &[key(KeyCode::Backspace), key(KeyCode::Delete)]);
        assert_eq!((e.text(), e.cursor()), ("ev1-run", 1));
        keys(&mut e, &[key(KeyCode::End), key(KeyCode::Left), ctrl('k')]);
        assert_eq!((e.text(), e.cursor()), ("ev1-ru", 6));
        keys(&mut e, &[key(KeyCode::Left), key(KeyCode::Left), ctrl('u')]);
        assert_eq!((e.text(), e.cursor()), ("ru", 0));
        keys(&mut e, &[ctrl('e'), key(KeyCode::Char('n'))]);
        assert_eq!((e.text(), e.cursor()), ("run", 3));
        keys(&mut e, &[ctrl('a')]);
        assert_eq!(e.cursor(), 0);
        // At the ends the keys do nothing (and are still editing keys).
        keys(&mut e, &[key(KeyCode::Left), key(KeyCode::Backspace)]);
        assert_eq!((e.text(), e.cursor()), ("run", 0));
        keys(
            &mut e,
            &[key(KeyCode::End), key(KeyCode::Right), key(KeyCode::Delete)],
        );
        assert_eq!((e.text(), e.cursor()), ("run", 3));
        // An unknown chord is swallowed, not typed; Enter and Esc are the caller's.
        assert!(e.edit(&ctrl('x'), 64));
        assert!(e.edit(&KeyEvent::new(KeyCode::Char('b'), KeyModifiers::ALT), 64));
        assert_eq!(e.text(), "run");
        // AltGr (Ctrl+Alt) types its symbol; Ctrl+Alt+letter is a chord.
        let altgr = KeyModifiers::CONTROL | KeyModifiers::ALT;
        assert!(e.edit(&KeyEvent::new(KeyCode::Char('@'), altgr), 64));
        assert!(e.edit(&KeyEvent::new(KeyCode::Char('q'), altgr), 64));
        assert_eq!(e.text(), "run@");
        assert!(!e.edit(&key(KeyCode::Enter), 64));
        assert!(!e.edit(&key(KeyCode::Esc), 64));
    }

    #[test]
    fn wide_characters_take_two_cells_in_the_window() {
        // 30 CJK characters (two cells each) in a 20-cell field, the cursor at the end: the
        // tail that fits with its `…` and the end cell, 1 + 9 * 2 + 1 = 20.
        let text: String = "名".repeat(30);
        let e = LineEdit::new(text.as_str());
        let (shown, at) = e.window(20);
        assert_eq!(shown, format!("…{}", "名".repeat(9)));
        assert_eq!(at, 10);
        // In the middle: both marks, the cursor's character shown.
        let mut e = LineEdit::new(format!("{}x{}", "名".repeat(15), "名".repeat(15)));
        e.cursor = 15;
        let (shown, at) = e.window(20);
        assert_eq!(shown.chars().nth(at), Some('x'), "{shown}");
        let cells: usize = shown.chars().map(|c| if c == '名' { 2 } else { 1 }).sum();
        assert!(
            cells <= 20 && shown.starts_with('…') && shown.ends_with('…'),
            "{shown}"
        );
    }

    #[test]
    fn multi_byte_characters_and_the_byte_limit() {
        let mut e = LineEdit::new("aé");
        keys(&mut e, &[key(KeyCode::Left), key(KeyCode::Char('ü'))]);
        assert_eq!((e.text(), e.cursor()), ("aüé", 2));
        keys(&mut e, &[key(KeyCode::Backspace)]);
        assert_eq!(e.text(), "aé");
        keys(&mut e, &[key(KeyCode::Delete)]);
        assert_eq!(e.text(), "a");
        // 3 bytes: a 2-byte character fits, a second one would not.
        let mut e = LineEdit::new("a");
        assert!(e.edit(&key(KeyCode::Char('é')), 3));
        assert!(e.edit(&key(KeyCode::Char('é')), 3));
        assert_eq!(e.text(), "aé");
    }

    #[test]
    fn the_window_keeps_the_cursor_in_view() {
        let e = LineEdit::new("short");
        assert_eq!(e.window(10), ("short".into(), 5));
        // At the end: the text's tail and the cell after it.
        let mut e = LineEdit::new("abcdefghijklmnop");
        assert_eq!(e.window(8), ("…klmnop".into(), 7));
        // At the start: the head, cut at the right.
        e.edit(&key(KeyCode::Home), 64);
        assert_eq!(e.window(8), ("abcdefg…".into(), 0));
        // In the middle: both ends cut, the cursor inside, never on a `…`.
        for _ in 0..8 {
            e.edit(&key(KeyCode::Right), 64);
        }
        let (shown, at) = e.window(8);
        assert_eq!(shown.chars().count(), 8);
        assert_eq!(shown.chars().nth(at), Some('i'), "{shown} {at}");
        assert!(shown.starts_with('…') && shown.ends_with('…'), "{shown}");
        // Every cursor position of a long text shows its character, unclipped.
        let text = "0123456789abcdefghij";
        for c in 0..=text.len() {
            let mut e = LineEdit::new(text);
            e.cursor = c;
            for w in 3..24 {
                let (shown, at) = e.window(w);
                // The shown text and, at the end, the cursor's own cell.
                let cells = shown.chars().count() + usize::from(at == shown.chars().count());
                assert!(cells <= w, "{c} {w} {shown}");
                let under = shown.chars().nth(at);
                assert_eq!(
                    under,
                    text.chars().nth(c),
                    "cursor {c}, width {w}: {shown} {at}"
                );
            }
        }
    }
}
