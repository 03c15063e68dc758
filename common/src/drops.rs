//! Messages a receiver dropped (wrong version, non-finite, stale, undecodable...),
//! counted by kind; the first message of each kind is logged, the rest only counted.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Dropped messages by kind, as named in `summary.json`'s `dropped_messages`.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct DropCounts(BTreeMap<String, u64>);

impl DropCounts {
    /// Counts `n` dropped messages of `kind`; `receiver` names who dropped them in the
    /// one warning logged per kind.
    pub fn add(&mut self, receiver: &'static str, kind: &str, n: u64) {
        if n == 0 {
            return;
        }
        let count = self.0.entry(kind.to_string()).or_insert(0);
        if *count == 0 {
            tracing::warn!(receiver, kind, "dropping a message (logged once per kind)");
        }
        *count += n;
    }

    /// `(kind, count)` pairs in kind order.
    pub fn kinds(&self) -> Vec<(String, u64)> {
        self.0.iter().map(|(k, n)| (k.clone(), *n)).collect()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_by_kind_and_ignores_zero() {
        let mut d = DropCounts::default();
        d.add("test", "stale_step", 2);
        d.add("test", "wrong_version", 1);
        d.add("test", "stale_step", 1);
        d.add("test", "never", 0);
        assert_eq!(d.kinds(), vec![("stale_step".to_string(), 3), ("wrong_version".to_string(), 1)]);
    }
}
