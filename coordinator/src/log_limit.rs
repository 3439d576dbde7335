//! Rate limiting of log lines per peer: a peer that floods the coordinator with bad
//! requests cannot flood its log. Pure, with time passed in by the caller.

use std::collections::HashMap;

/// Log lines allowed per peer in one window.
pub const LINES_PER_WINDOW: u32 = 20;

/// Length of a window in milliseconds.
pub const WINDOW_MS: u64 = 10_000;

/// Most peers tracked at once; past it, the oldest windows are forgotten.
const MAX_PEERS: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Window {
    started_ms: u64,
    lines: u32,
    suppressed: u64,
}

/// Whether a line may be logged, and how many of the peer's lines were suppressed
/// since the last one logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// Log it; `suppressed` lines of this peer were dropped before it.
    Log { suppressed: u64 },
    /// Drop it (counted, and reported with the next line logged).
    Drop,
}

/// Per-peer windows of at most [`LINES_PER_WINDOW`] lines per [`WINDOW_MS`].
#[derive(Debug, Default)]
pub struct LogLimiter {
    peers: HashMap<String, Window>,
}

impl LogLimiter {
    /// An empty limiter.
    pub fn new() -> Self {
        Self::default()
    }

    /// Decides on one line of `peer` at `now_ms`.
    pub fn admit(&mut self, peer: &str, now_ms: u64) -> Admit {
        if self.peers.len() >= MAX_PEERS && !self.peers.contains_key(peer) {
            self.peers
                .retain(|_, w| now_ms.saturating_sub(w.started_ms) < WINDOW_MS);
        }
        let w = self.peers.entry(peer.to_string()).or_insert(Window {
            started_ms: now_ms,
            lines: 0,
            suppressed: 0,
        });
        if now_ms.saturating_sub(w.started_ms) >= WINDOW_MS {
            w.started_ms = now_ms;
            w.lines = 0;
        }
        if w.lines >= LINES_PER_WINDOW {
            w.suppressed += 1;
            return Admit::Drop;
        }
        w.lines += 1;
        let suppressed = std::mem::take(&mut w.suppressed);
        Admit::Log { suppressed }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flooding_peer_is_cut_to_its_window_and_told_what_was_dropped() {
        let mut l = LogLimiter::new();
        let logged = (0..1000)
            .filter(|_| matches!(l.admit("10.0.0.9", 5), Admit::Log { .. }))
            .count();
        assert_eq!(logged, LINES_PER_WINDOW as usize);
        // Another peer is not affected.
        assert_eq!(l.admit("10.0.0.7", 5), Admit::Log { suppressed: 0 });
        // The next window reports the dropped lines once.
        let dropped = 1000 - u64::from(LINES_PER_WINDOW);
        assert_eq!(
            l.admit("10.0.0.9", 5 + WINDOW_MS),
            Admit::Log {
                suppressed: dropped
            }
        );
        assert_eq!(
            l.admit("10.0.0.9", 6 + WINDOW_MS),
            Admit::Log { suppressed: 0 }
        );
    }

    #[test]
    fn many_peers_stay_bounded() {
        let mut l = LogLimiter::new();
        for i in 0..3 * MAX_PEERS as u64 {
            l.admit(&format!("peer-{i}"), i * WINDOW_MS);
        }
        assert!(l.peers.len() <= MAX_PEERS + 1);
    }
}
