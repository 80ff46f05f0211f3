//! The importers on seeded mutations of real recordings (a stable stand-in
//! for fuzzing them: their crate carries burn, too heavy for cargo-fuzz's
//! sanitizer builds here): bytes replaced, lines cut, duplicated, swapped
//! or truncated. Every result is a trace or an error naming the file;
//! nothing panics, and with `strict` nothing malformed is accepted
//! silently.

mod common;
use common::{data, ipin_slice, Rng};

use magloc_train::import::{self, Format, Options};

fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for _ in 0..1 + rng.below(4) {
        let i = rng.below(lines.len());
        match rng.below(6) {
            0 => {
                let l = &mut lines[i];
                if !l.is_empty() {
                    let mut b = l.clone().into_bytes();
                    let j = rng.below(b.len());
                    b[j] = b";,-.0123456789eE\tnaNx "[rng.below(22)];
                    *l = String::from_utf8_lossy(&b).into_owned();
                }
            }
            1 => {
                let l = &mut lines[i];
                let cut = rng.below(l.len() + 1);
                l.truncate(l.char_indices().nth(cut).map_or(l.len(), |(k, _)| k));
            }
            2 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            3 => {
                let j = rng.below(lines.len());
                lines.swap(i, j);
            }
            4 => lines[i] = String::new(),
            _ => lines.truncate(i.max(1)),
        }
    }
    lines.join("\n") + "\n"
}

fn run(format: Format, name: &str, original: &str, rounds: usize, seed: u64) {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Rng(seed);
    let (mut ok, mut refused) = (0, 0);
    for _ in 0..rounds {
        let text = mutate(original, &mut rng);
        let p = dir.path().join(name);
        std::fs::write(&p, &text).unwrap();
        for strict in [false, true] {
            let opts = Options {
                strict,
                ..Default::default()
            };
            match import::parse(format, &p, &opts) {
                Ok(_) => ok += 1,
                Err(e) => {
                    refused += 1;
                    let msg = format!("{e:#}");
                    assert!(
                        msg.contains(name),
                        "an error that does not name the file: {msg}"
                    );
                }
            }
        }
    }
    assert!(
        ok > 0 && refused > 0,
        "{name}: {ok} accepted, {refused} refused"
    );
}

#[test]
fn mutated_ipin_logs_are_parsed_or_refused_by_name() {
    let text = ipin_slice("IPIN2023_T3_TrainingTrial02_repetition01.txt", 40.0);
    run(Format::Ipin, "ipin.txt", &text, 60, 1);
}

#[test]
fn mutated_ilc_logs_are_parsed_or_refused_by_name() {
    let p = data().join("indoor-location-competition-20-sample/data/site2/F4/path_data_files/5dd3bbcb44333f00067aa7fa.txt");
    let text: String = std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .take(3000)
        .map(|l| format!("{l}\n"))
        .collect();
    run(Format::Ilc, "ilc.txt", &text, 60, 2);
}
