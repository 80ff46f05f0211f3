//! Helpers shared by the integration tests: where the recordings are, and
//! slices of them.

#![allow(dead_code)] // each test file uses what it needs

use std::path::{Path, PathBuf};

/// `$MAGLOC_DATA`, else `../shared/data` beside the repository.
pub fn data() -> PathBuf {
    std::env::var_os("MAGLOC_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
}

/// The IPIN training logfiles' folder.
pub const IPIN: &str = "ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)";

/// The lines of an IPIN logfile up to AppTimestamp `until` (header included).
pub fn ipin_slice(name: &str, until: f64) -> String {
    let text = std::fs::read_to_string(data().join(IPIN).join(name)).unwrap();
    text.lines()
        .filter(|l| {
            l.starts_with('%')
                || l.split(';')
                    .nth(1)
                    .and_then(|t| t.parse::<f64>().ok())
                    .is_some_and(|t| t <= until)
        })
        .map(|l| format!("{l}\n"))
        .collect()
}
