//! Text that comes from the network (worker host names, worker error messages, run ids
//! and hashes in requests), made safe to log or echo: bounded in length, with every
//! control character (newlines, ANSI escape sequences, ...) escaped, so that a peer can
//! neither grow the log without bound nor forge lines in it.

use std::fmt::Write;

/// Longest host name kept from a registration, in characters.
pub const MAX_HOSTNAME_CHARS: usize = 253;

/// Longest worker message shown in a log line, in characters.
pub const MAX_MESSAGE_CHARS: usize = 512;

/// Longest identifier (run id, spec hash) echoed in an error, in characters.
pub const MAX_ID_CHARS: usize = 80;

/// `text` with control characters escaped (`\n`, `\u{1b}`, ...) and cut after
/// `max_chars` characters; a cut says how many bytes were left out.
pub fn shown(text: &str, max_chars: usize) -> String {
    let mut out = String::with_capacity(text.len().min(max_chars + 16));
    for (kept, (at, c)) in text.char_indices().enumerate() {
        if kept == max_chars {
            let _ = write!(out, "... ({} more bytes)", text.len() - at);
            return out;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// An identifier from a request, quoted for an error message (see [`MAX_ID_CHARS`]).
pub fn quoted_id(id: &str) -> String {
    format!("`{}`", shown(id, MAX_ID_CHARS))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_escaped() {
        assert_eq!(shown("a\nb\u{1b}[31mc\r", 100), "a\\nb\\u{1b}[31mc\\r");
        assert_eq!(shown("host-01.example", 100), "host-01.example");
        assert_eq!(shown("Zürich", 100), "Zürich");
    }

    #[test]
    fn long_text_is_cut_and_says_how_much() {
        let long = "x".repeat(3_000_000);
        let s = shown(&long, 10);
        assert_eq!(s, "xxxxxxxxxx... (2999990 more bytes)");
        assert!(shown(&"\n".repeat(1000), 5).len() < 40);
        assert_eq!(
            quoted_id(&"r".repeat(100_000)).len(),
            80 + 2 + "... (99920 more bytes)".len()
        );
    }
}
