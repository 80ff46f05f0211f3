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

/// A seeded xorshift generator, for the tests' generated bad inputs.
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 bits.
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// A whole number below `n` (0 for `n` = 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// A number in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The line of a Markdown table in `text` that starts with `start` (a
/// command's printed table); the test fails, showing `text`, without it.
pub fn table_row<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no row {start:?} in:\n{text}"))
}

/// The mean error of `magloc eval`'s summary row (`| all | n | mean m | ...`).
pub fn eval_mean(text: &str) -> f64 {
    let all = table_row(text, "| all |");
    all.split('|')
        .nth(3)
        .and_then(|m| m.trim().strip_suffix(" m"))
        .and_then(|m| m.parse().ok())
        .unwrap_or_else(|| panic!("no mean in {all:?}"))
}
