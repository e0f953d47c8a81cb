//! The command line at the bottom of the console: editing, history, and what a key
//! means (run the line, quit).

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

/// What a key asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Action {
    None,
    /// Run this line (an operator script line, as `amb operator --exec` takes).
    Submit(String),
    Quit,
}

/// Longest line accepted (characters).
const MAX_LINE: usize = 512;
/// Lines kept in the history.
const HISTORY: usize = 100;

/// A one-line editor with history.
#[derive(Debug, Clone, Default)]
pub struct LineEditor {
    text: Vec<char>,
    /// Cursor position in characters.
    cursor: usize,
    history: Vec<String>,
    /// Position while browsing the history (None: editing a new line).
    browsing: Option<usize>,
}

/// Lines that end the console instead of going to the controller.
pub fn is_quit(line: &str) -> bool {
    matches!(line.trim(), "q" | "quit" | "exit")
}

impl LineEditor {
    pub fn new() -> LineEditor {
        LineEditor::default()
    }

    pub fn text(&self) -> String {
        self.text.iter().collect()
    }

    pub fn cursor(&self) -> usize {
        self.cursor
    }

    fn set(&mut self, s: &str) {
        self.text = s.chars().take(MAX_LINE).collect();
        self.cursor = self.text.len();
    }

    /// Handle one key event.
    pub fn handle(&mut self, k: KeyEvent) -> Action {
        if k.kind == KeyEventKind::Release {
            return Action::None;
        }
        let ctrl = k.modifiers.contains(KeyModifiers::CONTROL);
        match k.code {
            KeyCode::Char('c' | 'd') if ctrl => return Action::Quit,
            KeyCode::Char('u') if ctrl => {
                self.text.drain(..self.cursor);
                self.cursor = 0;
            }
            KeyCode::Char('a') if ctrl => self.cursor = 0,
            KeyCode::Char('e') if ctrl => self.cursor = self.text.len(),
            // `q` on an empty line quits; inside a line it is a letter.
            KeyCode::Char('q') if self.text.is_empty() && !ctrl => return Action::Quit,
            KeyCode::Char(c) if !ctrl && self.text.len() < MAX_LINE && !c.is_control() => {
                self.text.insert(self.cursor, c);
                self.cursor += 1;
            }
            KeyCode::Esc => return Action::Quit,
            KeyCode::Enter => {
                let line = self.text();
                self.text.clear();
                self.cursor = 0;
                self.browsing = None;
                let t = line.trim();
                if t.is_empty() {
                    return Action::None;
                }
                if self.history.last().map(String::as_str) != Some(t) {
                    if self.history.len() >= HISTORY {
                        self.history.remove(0);
                    }
                    self.history.push(t.to_string());
                }
                return Action::Submit(t.to_string());
            }
            KeyCode::Backspace if self.cursor > 0 => {
                self.cursor -= 1;
                self.text.remove(self.cursor);
            }
            KeyCode::Delete if self.cursor < self.text.len() => {
                self.text.remove(self.cursor);
            }
            KeyCode::Left => self.cursor = self.cursor.saturating_sub(1),
            KeyCode::Right => self.cursor = (self.cursor + 1).min(self.text.len()),
            KeyCode::Home => self.cursor = 0,
            KeyCode::End => self.cursor = self.text.len(),
            KeyCode::Up if !self.history.is_empty() => {
                let i = match self.browsing {
                    None => self.history.len() - 1,
                    Some(i) => i.saturating_sub(1),
                };
                self.browsing = Some(i);
                let h = self.history[i].clone();
                self.set(&h);
            }
            KeyCode::Down => match self.browsing {
                Some(i) if i + 1 < self.history.len() => {
                    self.browsing = Some(i + 1);
                    let h = self.history[i + 1].clone();
                    self.set(&h);
                }
                Some(_) => {
                    self.browsing = None;
                    self.set("");
                }
                None => {}
            },
            _ => {}
        }
        Action::None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(c: KeyCode) -> KeyEvent {
        KeyEvent::new(c, KeyModifiers::NONE)
    }

    fn typed(e: &mut LineEditor, s: &str) {
        for c in s.chars() {
            assert_eq!(e.handle(key(KeyCode::Char(c))), Action::None);
        }
    }

    #[test]
    fn editing_history_and_quitting() {
        let mut e = LineEditor::new();
        typed(&mut e, "spin 2000");
        e.handle(key(KeyCode::Left));
        e.handle(key(KeyCode::Left));
        e.handle(key(KeyCode::Backspace));
        assert_eq!(e.text(), "spin 200");
        assert_eq!(
            e.handle(key(KeyCode::Enter)),
            Action::Submit("spin 200".into())
        );
        assert_eq!(e.text(), "");
        // Up brings the line back; `q` inside a line is a letter.
        e.handle(key(KeyCode::Up));
        assert_eq!(e.text(), "spin 200");
        e.handle(key(KeyCode::Char('q')));
        assert_eq!(e.text(), "spin 200q");
        e.handle(KeyEvent::new(KeyCode::Char('u'), KeyModifiers::CONTROL));
        assert_eq!(e.text(), "");
        assert_eq!(e.handle(key(KeyCode::Enter)), Action::None);
        assert_eq!(e.handle(key(KeyCode::Char('q'))), Action::Quit);
        assert_eq!(e.handle(key(KeyCode::Esc)), Action::Quit);
        assert_eq!(
            e.handle(KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)),
            Action::Quit
        );
        assert!(is_quit(" quit ") && !is_quit("quitter"));
    }
}
