//! The fuzz targets' bodies (`magloc_shared::fuzzing`, run by cargo-fuzz in
//! `shared/fuzz`) on seeded mutations of real files, on stable, in CI: the
//! weight file exported from the IPIN model (`tests/fixtures`) flipped,
//! truncated, extended and, with the CRC recomputed, corrupted inside, so
//! that the decoder's shape and value checks are reached; and traces the
//! same way. Nothing may panic.

use magloc_shared::format::weights::{WeightError, Weights};
use magloc_shared::fuzzing;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn fixture() -> Vec<u8> {
    let p =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/ipin-floor0.mlw");
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn recrc(b: &mut [u8]) {
    let n = b.len();
    let c = magloc_shared::format::crc::crc32(&b[..n - 4]);
    b[n - 4..].copy_from_slice(&c.to_le_bytes());
}

#[test]
fn the_real_weight_file_decodes_and_runs() {
    let bytes = fixture();
    let w = Weights::from_bytes(&bytes).unwrap();
    assert_eq!(w.name, "ipin-floor0");
    fuzzing::weights(&bytes);
}

#[test]
fn mutated_weight_files_never_panic() {
    let bytes = fixture();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut refused, mut past_crc) = (0, 0);
    for round in 0..400 {
        let mut b = bytes.clone();
        match round % 5 {
            0 => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 => b.truncate(rng.below(b.len())),
            2 => b.insert(rng.below(b.len()), rng.next() as u8),
            // Inside the contents, with a correct CRC: the decoder's own
            // checks must catch it (or the pipeline must run it).
            _ => {
                for _ in 0..1 + rng.below(3) {
                    let i = 8 + rng.below(b.len() - 12);
                    b[i] = rng.next() as u8;
                }
                recrc(&mut b);
                past_crc += 1;
            }
        }
        if Weights::from_bytes(&b).is_err() {
            refused += 1;
        }
        fuzzing::weights(&b);
    }
    assert!(refused > 100, "only {refused} of 400 refused");
    assert_eq!(past_crc, 160);
}

#[test]
fn a_shape_lie_behind_a_good_crc_is_refused_by_name() {
    let bytes = fixture();
    let w = Weights::from_bytes(&bytes).unwrap();
    // Change one layer's declared width, keep its data, re-encode.
    let mut lie = w.clone();
    lie.embedding.inputs += 1;
    let b = lie.to_bytes().unwrap();
    assert_eq!(
        Weights::from_bytes(&b),
        Err(WeightError::Shape("embedding"))
    );
}

/// Found by the fuzzer: a bias near `i32::MAX` overflowed the accumulator
/// (a panic with overflow checks, garbage without). Accumulators saturate.
#[test]
fn extreme_biases_saturate_instead_of_overflowing() {
    let bytes = fixture();
    let w = Weights::from_bytes(&bytes).unwrap();
    for extreme in [i32::MAX, i32::MIN] {
        let mut lie = w.clone();
        let big: Vec<u8> = (0..lie.embedding.outputs)
            .flat_map(|_| extreme.to_le_bytes())
            .collect();
        lie.embedding.bias = &big;
        let conv_big: Vec<u8>;
        if let Some(im) = &mut lie.images {
            conv_big = (0..im.conv[0].kernel.outputs)
                .flat_map(|_| extreme.to_le_bytes())
                .collect();
            im.conv[0].kernel.bias = &conv_big;
        }
        fuzzing::weights(&lie.to_bytes().unwrap());
    }
}

/// The fuzzer's crashing input itself (from before the self-test field
/// joined the format, so today it is refused earlier; kept as found).
#[test]
fn the_fuzzers_crash_input_runs_clean() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/fuzz-weights-crash-1e88c5a6.bin");
    fuzzing::weights(&std::fs::read(p).unwrap());
}

#[test]
fn mutated_traces_never_panic_and_both_readers_agree() {
    use magloc_shared::format::trace::{encode, Frame, MagUnit, Sample, TraceHeader, VERSION};
    let h = TraceHeader {
        version: VERSION,
        source: "fuzz",
        recording: "seed",
        device: "none",
        sample_rate_hz: 50.0,
        t0: 0.0,
        frame: Frame::Device,
        mag_unit: MagUnit::MicroTesla,
        has_imu: true,
        has_orientation: true,
        has_position: true,
        origin: None,
        floor: Some(0),
        n_samples: 0,
    };
    let samples: Vec<Sample> = (0..200)
        .map(|k| Sample {
            t: k as f32 * 0.02,
            acc: [0.1, 0.2, 9.8],
            gyro: [0.0, 0.0, 0.1],
            mag: [20.0, -4.0, -40.0 + k as f32 * 0.01],
            orientation: (k % 2 == 0).then_some([1.0, 0.0, 0.0, 0.0]),
            position: (k % 5 == 0).then_some([k as f32, 0.0]),
        })
        .collect();
    let bytes = encode(&h, &samples).unwrap();
    fuzzing::trace(&bytes);
    let mut rng = Rng(42);
    for round in 0..400 {
        let mut b = bytes.clone();
        match round % 4 {
            0 => {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
            1 => b.truncate(rng.below(b.len())),
            _ => {
                let i = 8 + rng.below(b.len() - 12);
                b[i] = rng.next() as u8;
                recrc(&mut b);
            }
        }
        fuzzing::trace(&b);
    }
}
