//! Errors from reading and building scenes. Each names the file and, where known, the line.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    #[error("{}:{line}: {message}", path.display())]
    Parse { path: PathBuf, line: usize, message: String },
    /// A problem at a line and column (pbrt files).
    #[error("{}:{line}:{column}: {message}", path.display())]
    At { path: PathBuf, line: usize, column: usize, message: String },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("scene {scene}: {message}")]
    Build { scene: String, message: String },
    /// `--strict`: the scene loaded only with approximations, the loader's warnings (each
    /// "file:line: …" for pbrt-v4 files).
    #[error("{}", strict_message(warnings))]
    Strict { warnings: Vec<String> },
}

fn strict_message(warnings: &[String]) -> String {
    let n = warnings.len();
    let (noun, verb) =
        if n == 1 { ("approximation", "it is") } else { ("approximations", "each is") };
    format!(
        "{}\n(--strict: the scene loads only with {n} {noun}; without --strict {verb} a warning)",
        warnings.join("\n")
    )
}

impl SceneError {
    pub fn io(path: impl Into<PathBuf>, message: impl Into<String>) -> SceneError {
        SceneError::Io { path: path.into(), message: message.into() }
    }

    pub fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> SceneError {
        SceneError::Parse { path: path.into(), line, message: message.into() }
    }

    pub fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> SceneError {
        SceneError::Invalid { path: path.into(), message: message.into() }
    }
}

/// `text` safe for a terminal: control characters other than newline and tab (which a
/// garbage input line may carry: escape sequences, NULs, carriage returns) written as
/// escapes, e.g. `\u{1b}`.
pub fn printable(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() && c != '\n' && c != '\t' {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Non-fatal problems met while loading, each kept (and reported) once.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Warnings {
    messages: Vec<String>,
    keys: std::collections::HashSet<String>,
}

impl Warnings {
    pub fn new() -> Warnings {
        Warnings::default()
    }

    /// Records `message` (control characters escaped, see [`printable`]) unless the same
    /// message was recorded before.
    pub fn warn(&mut self, message: impl Into<String>) {
        let message = printable(&message.into());
        if self.keys.insert(message.clone()) {
            self.messages.push(message);
        }
    }

    /// Records `message` only for the first call with this `key` (e.g. file + statement).
    pub fn warn_once(&mut self, key: impl Into<String>, message: impl FnOnce() -> String) {
        let key = format!("\u{0}{}", key.into());
        if self.keys.insert(key) {
            self.messages.push(printable(&message()));
        }
    }

    pub fn messages(&self) -> &[String] {
        &self.messages
    }

    pub fn into_messages(self) -> Vec<String> {
        self.messages
    }

    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }

    /// Moves `other`'s messages here (keeping the once-only rule).
    pub fn append(&mut self, other: Warnings) {
        for key in other.keys {
            self.keys.insert(key);
        }
        for m in other.messages {
            if !self.messages.contains(&m) {
                self.messages.push(m);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped_in_warnings() {
        assert_eq!(printable("a\u{1b}[31mb\rc\u{0}\nd\te"), "a\\u{1b}[31mb\\rc\\u{0}\nd\te");
        let mut w = Warnings::new();
        w.warn("bad \u{7} bell");
        w.warn_once("k", || "bad \u{1b} escape".to_owned());
        assert_eq!(w.messages(), ["bad \\u{7} bell", "bad \\u{1b} escape"]);
    }
}
