//! The records a run keeps in `parts/` while it runs (read by a resume and
//! by the summary): each invocation's [`Invocation`] and each committed
//! part's [`PartChecksums`]. Plain data, so that the summary and the parts
//! share them without importing each other.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One invocation of a run (a start or a resume), as its part writer
/// records it in `parts/invocation-*.json` at every commit, so that the
/// summary of a resumed run can report the whole run's time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Invocation {
    /// The session id its parts are named by (`part-SESSION-SEQ`).
    pub session: String,
    /// When it started, RFC 3339.
    pub started_at: String,
    /// Wall time from its start to its last commit, s.
    pub wall_s: f64,
    /// Its worker threads.
    pub threads: usize,
    /// Cases it committed (on resume, counted from its parts found good:
    /// its record may predate its last commit).
    pub cases: usize,
    /// Its peak resident memory, MiB (Linux).
    pub peak_rss_mib: Option<f64>,
}

/// A committed part's checksum record, `parts/part-….sha256.json`: each of
/// its files' name → sha256 (hex), written just before its cases file.
pub type PartChecksums = BTreeMap<String, String>;

#[cfg(test)]
mod tests {
    use super::*;

    /// A stopped run's records as raceway wrote them before this module
    /// (format 1).
    const INVOCATION: &str = include_str!("../../tests/fixtures/format-1/invocation.json");
    const CHECKSUMS: &str = include_str!("../../tests/fixtures/format-1/part.sha256.json");

    #[test]
    fn todays_part_records_read_and_write_back_the_same_text() {
        let inv: Invocation = serde_json::from_str(INVOCATION).unwrap();
        assert_eq!(inv.threads, 1);
        assert!(inv.cases > 0 && inv.wall_s > 0.0);
        assert!(inv.started_at.ends_with('Z'));
        assert_eq!(serde_json::to_string(&inv).unwrap(), INVOCATION);
        let sums: PartChecksums = serde_json::from_str(CHECKSUMS).unwrap();
        assert!(sums.keys().any(|f| f.ends_with(".cases.parquet")));
        assert!(sums.values().all(|s| s.len() == 64));
        assert_eq!(serde_json::to_string(&sums).unwrap(), CHECKSUMS);
    }
}
