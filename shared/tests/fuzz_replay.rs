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

/// Overwrites one to three bytes of `b` from `from` up to its CRC, and
/// recomputes the CRC: the decoder's own checks must catch it (or the
/// pipeline must run it).
fn corrupt_inside(b: &mut [u8], rng: &mut Rng, from: usize) {
    for _ in 0..1 + rng.below(3) {
        let i = from + rng.below(b.len() - 4 - from);
        b[i] = rng.next() as u8;
    }
    recrc(b);
}

/// Runs `b` through the weights target; whether the decoder refused it.
fn refused(b: &[u8]) -> bool {
    let no = Weights::from_bytes(b).is_err();
    fuzzing::weights(b);
    no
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
            // Inside the contents, with a correct CRC.
            _ => {
                corrupt_inside(&mut b, &mut rng, 8);
                past_crc += 1;
            }
        }
        refused += usize::from(self::refused(&b));
    }
    assert!(refused > 100, "only {refused} of 400 refused");
    assert_eq!(past_crc, 160);
}

/// The fixture's network with its GRU carrying its state (version 4).
fn carried_file() -> Vec<u8> {
    let bytes = fixture();
    let mut w = Weights::from_bytes(&bytes).unwrap();
    w.head = w.head.carried(0).unwrap();
    w.version = w.layout_version();
    w.self_test = None;
    let b = w.to_bytes().unwrap();
    assert_eq!(Weights::from_bytes(&b).unwrap().version, 4);
    b
}

#[test]
fn mutated_carried_gru_files_never_panic() {
    let bytes = carried_file();
    fuzzing::weights(&bytes);
    let mut rng = Rng(0xCA22_1ED0_0000_0004);
    let mut refused = 0;
    for _ in 0..200 {
        let mut b = bytes.clone();
        corrupt_inside(&mut b, &mut rng, 8);
        refused += usize::from(self::refused(&b));
    }
    assert!(refused > 20, "only {refused} of 200 refused");
    // The version byte lowered to 3: refused by name.
    let mut v3 = bytes.clone();
    v3[8] = 3;
    recrc(&mut v3);
    assert_eq!(Weights::from_bytes(&v3), Err(WeightError::BadValue("head")));
}

/// The fixture's network and path map, with a turn rate on every node
/// (version 5: the turns follow the rest of the file), and the length of
/// that trailing part.
fn turn_file() -> (Vec<u8>, usize) {
    let bytes = fixture();
    let mut w = Weights::from_bytes(&bytes).unwrap();
    let mut m = w.path_map.unwrap();
    let rate: Vec<u8> = (0..m.len())
        .flat_map(|i| ((i % 700) as i16 - 350).to_le_bytes())
        .collect();
    // Leaked: the file borrows it, as from a flash slot.
    let rate: &'static [u8] = Box::leak(rate.into_boxed_slice());
    m.turn = Some(magloc_shared::pipeline::pathfilter::Turn {
        sigma: 0.1,
        blocks: 3,
        rate,
    });
    w.path_map = Some(m);
    w.version = w.layout_version();
    w.self_test = None;
    let b = w.to_bytes().unwrap();
    assert_eq!(Weights::from_bytes(&b).unwrap().version, 5);
    let tail = postcard::to_stdvec(&m.turn).unwrap().len();
    (b, tail)
}

#[test]
fn mutated_turn_files_never_panic_and_their_lies_are_named() {
    let (bytes, tail) = turn_file();
    fuzzing::weights(&bytes);
    let mut rng = Rng(0x7E21_0000_0000_0005);
    let mut refused = 0;
    for k in 0..400 {
        let mut b = bytes.clone();
        // Half anywhere, half inside the trailing turns.
        let from = if k % 2 == 0 { 8 } else { b.len() - 4 - tail };
        corrupt_inside(&mut b, &mut rng, from);
        refused += usize::from(self::refused(&b));
    }
    assert!(refused > 20, "only {refused} of 400 refused");
    // The turns cut short, or a version that has no turns: named.
    let n = bytes.len();
    let mut cut = [&bytes[..n - 6], &bytes[n - 4..]].concat();
    recrc(&mut cut);
    assert_eq!(Weights::from_bytes(&cut), Err(WeightError::Malformed));
    let mut v4 = bytes.clone();
    v4[8] = 4;
    recrc(&mut v4);
    assert_eq!(Weights::from_bytes(&v4), Err(WeightError::TrailingBytes));
    // A deviation that is not positive, behind a good CRC.
    let mut w = Weights::from_bytes(&bytes).unwrap();
    let mut m = w.path_map.unwrap();
    m.turn = m
        .turn
        .map(|t| magloc_shared::pipeline::pathfilter::Turn { sigma: -0.1, ..t });
    w.path_map = Some(m);
    assert_eq!(
        Weights::from_bytes(&w.to_bytes().unwrap()),
        Err(WeightError::BadValue("path_map.turn.sigma"))
    );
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

/// The fixture's frame and windows with no network and a synthetic floor
/// map (a 12 m x 10 m floor; the field known on its west half), encoded:
/// the floor map's fields for the mutations to reach.
fn floor_file() -> Vec<u8> {
    use magloc_shared::format::weights::Head;
    use magloc_shared::nn::quant::Matrix;
    use magloc_shared::pipeline::floormap::FloorMap;
    use magloc_shared::pipeline::particles::FilterParams;
    use magloc_shared::pipeline::pdr::PdrParams;
    let bytes = fixture();
    let w = Weights::from_bytes(&bytes).unwrap();
    let (fx, fy, wx, wy) = (12usize, 10usize, 24usize, 20usize);
    let mean: Vec<u8> = (0..2 * fx * fy).map(|i| (i * 37 % 251) as u8).collect();
    let spread: Vec<u8> = (0..fx * fy)
        .map(|i| if i % fx < 6 { 20 } else { 255 })
        .collect();
    let walkable: Vec<u8> = (0..(wx * wy).div_ceil(8))
        .map(|i| if i % 3 == 0 { 0 } else { 0xff })
        .collect();
    let mut floor = w.clone();
    floor.images = None;
    floor.levels = None;
    floor.embedding = Matrix::EMPTY;
    floor.head = Head::None;
    floor.path_map = None;
    floor.self_test = None;
    floor.floor_map = Some(FloorMap {
        origin: [-1.0, -1.0],
        field_origin: [0.0, 0.0],
        cell_m: 1.0,
        size: [fx as u16, fy as u16],
        walk_cell_m: 0.5,
        walk_size: [wx as u16, wy as u16],
        prior_mean: [20.0, -40.0],
        prior_std: [4.0, 6.0],
        noise: [1.5, 1.5],
        mean: &mean,
        spread: &spread,
        walkable: &walkable,
        pdr: PdrParams::DEFAULT,
        filter: FilterParams {
            particles: 64,
            ..FilterParams::DEFAULT
        },
        packed: None,
    });
    let b = floor.to_bytes().unwrap();
    Weights::from_bytes(&b).unwrap();
    b
}

#[test]
fn mutated_floor_map_files_never_panic() {
    let bytes = floor_file();
    fuzzing::weights(&bytes);
    let mut rng = Rng(0x51AB_1E5E_ED00_0001);
    let mut refused = 0;
    for round in 0..400 {
        let mut b = bytes.clone();
        match round % 4 {
            0 => b.truncate(rng.below(b.len())),
            // Inside the contents, with a correct CRC: mostly the floor
            // map's bytes, which are most of the file.
            _ => corrupt_inside(&mut b, &mut rng, 8),
        }
        refused += usize::from(self::refused(&b));
    }
    assert!(refused > 50, "only {refused} of 400 refused");
}

#[test]
fn floor_map_lies_are_refused_by_name() {
    let bytes = floor_file();
    let w = Weights::from_bytes(&bytes).unwrap();
    let m = w.floor_map.unwrap();
    let short = &m.mean[1..];
    for (lie, want) in [
        (
            magloc_shared::pipeline::floormap::FloorMap { mean: short, ..m },
            WeightError::Shape("floor_map"),
        ),
        (
            magloc_shared::pipeline::floormap::FloorMap {
                noise: [f32::NAN, 1.0],
                ..m
            },
            WeightError::BadValue("floor_map.noise"),
        ),
        (
            magloc_shared::pipeline::floormap::FloorMap {
                pdr: magloc_shared::pipeline::pdr::PdrParams {
                    step_m: 0.0,
                    ..m.pdr
                },
                ..m
            },
            WeightError::BadValue("pdr.step_m"),
        ),
        (
            magloc_shared::pipeline::floormap::FloorMap {
                filter: magloc_shared::pipeline::particles::FilterParams {
                    particles: 5000,
                    ..m.filter
                },
                ..m
            },
            WeightError::BadValue("filter.particles"),
        ),
    ] {
        let mut l = w.clone();
        l.floor_map = Some(lie);
        assert_eq!(Weights::from_bytes(&l.to_bytes().unwrap()), Err(want));
    }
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
        has_pressure: true,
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
            pressure: (k % 3 != 0).then_some(976.0 + k as f32 * 1e-3),
            floor: (k % 7 != 0).then_some(k as i16 / 50 - 2),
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

/// The signature target on mutations of the real weight file signed with
/// the fuzzing key (RFC 8032's first test seed): only the file as signed
/// verifies; every mutation is refused, none panics.
#[test]
fn mutated_signed_files_never_panic_and_never_verify() {
    use magloc_shared::format::signature::{self, public_key, sign, verify};
    let seed: [u8; 32] = [
        0x9d, 0x61, 0xb1, 0x9d, 0xef, 0xfd, 0x5a, 0x60, 0xba, 0x84, 0x4a, 0xf4, 0x92, 0xec, 0x2c,
        0xc4, 0x44, 0x49, 0xc5, 0x69, 0x7b, 0x32, 0x69, 0x19, 0x70, 0x3b, 0xac, 0x03, 0x1c, 0xae,
        0x7f, 0x60,
    ];
    assert_eq!(public_key(&seed), fuzzing::FUZZ_KEY);
    let signed = sign(&fixture(), 4, &seed).unwrap();
    assert_eq!(verify(&signed, &[fuzzing::FUZZ_KEY]).unwrap().release, 4);
    fuzzing::signed(&signed);
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let n = signed.len();
    for round in 0..300 {
        let mut b = signed.clone();
        match round % 3 {
            // Anywhere, and in the trailer especially.
            0 => {
                let i = rng.below(n);
                b[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = n - signature::TRAILER_LEN + rng.below(signature::TRAILER_LEN);
                b[i] = b[i].wrapping_add(1 + rng.below(255) as u8);
            }
            _ => b.truncate(rng.below(n)),
        }
        assert!(verify(&b, &[fuzzing::FUZZ_KEY]).is_err(), "round {round}");
        fuzzing::signed(&b);
    }
}
