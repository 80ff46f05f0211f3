//! The bodies of the fuzz targets (`shared/fuzz`, cargo-fuzz), here so that
//! the host tests run them too, on mutations of real files, without nightly.

use crate::format::trace::TraceReader;
use crate::format::trace_stream::TraceStream;
use crate::format::weights::Weights;
use crate::pipeline::locator::BoardLocator;
use crate::pipeline::reading::Reading;

/// Decodes `data` as a weight file, and again with its last four bytes
/// replaced by the right CRC (so that a fuzzer, which cannot forge CRCs,
/// reaches the decoder's shape and value checks); whatever decodes is built
/// into the board's pipeline and fed a few readings. Panics only on a bug.
pub fn weights(data: &[u8]) {
    run_weights(data);
    if data.len() >= 12 {
        let mut fixed = data.to_vec();
        let n = fixed.len();
        let c = crate::format::crc::crc32(&fixed[..n - 4]);
        fixed[n - 4..].copy_from_slice(&c.to_le_bytes());
        run_weights(&fixed);
    }
}

fn run_weights(data: &[u8]) {
    let Ok(w) = Weights::from_bytes(data) else {
        return;
    };
    let Ok(mut loc) = BoardLocator::new(w.clone()) else {
        return;
    };
    let n = w.features.window_len + 2 * w.features.step;
    for k in 0..n.min(2000) {
        let a = k as f32 * 0.1;
        let r = Reading {
            acc: [0.0, libm::sinf(a), 9.8],
            gyro: [0.01, 0.0, libm::cosf(a)],
            mag: [20.0 + libm::sinf(a), -5.0, -40.0],
        };
        let _ = loc.push(r);
    }
}

/// Reads `data` as a trace with both readers; they must agree.
pub fn trace(data: &[u8]) {
    let whole: Option<std::vec::Vec<_>> = TraceReader::new(data)
        .ok()
        .and_then(|r| r.collect::<Result<std::vec::Vec<_>, _>>().ok());
    let mut s: TraceStream<256> = TraceStream::new();
    let mut at = 0;
    let mut read = |buf: &mut [u8]| -> Result<usize, ()> {
        let n = buf.len().min(data.len() - at).min(97);
        buf[..n].copy_from_slice(&data[at..at + n]);
        at += n;
        Ok(n)
    };
    let mut streamed = std::vec::Vec::new();
    let ok = loop {
        match s.next_sample(&mut read) {
            Ok(Some(x)) => streamed.push(x),
            Ok(None) => break true,
            Err(_) => break false,
        }
    };
    if let Some(w) = whole {
        assert!(ok, "the stream refused a trace the reader accepts");
        assert_eq!(w, streamed);
    }
}

/// The key [`slot`] and [`signed`] trust: RFC 8032's first test key (its
/// seed is public; nothing but fuzzing trusts it).
pub const FUZZ_KEY: crate::format::signature::PublicKey = [
    0xd7, 0x5a, 0x98, 0x01, 0x82, 0xb1, 0x0a, 0xb7, 0xd5, 0x4b, 0xfe, 0xd3, 0xc9, 0x64, 0x07, 0x3a,
    0x0e, 0xe1, 0x72, 0xf3, 0xda, 0xa6, 0x23, 0x25, 0xaf, 0x02, 0x1a, 0x68, 0xf7, 0x07, 0x51, 0x1a,
];

/// Opens `data` as a weight slot, and again with the header's CRCs made
/// right (so that the fuzzer reaches the length, body and signature
/// checks).
pub fn slot(data: &[u8]) {
    use crate::format::slots::{open, Header, HEADER_LEN};
    let _ = open(data, &[FUZZ_KEY], 3);
    if data.len() >= HEADER_LEN {
        let mut fixed = data.to_vec();
        fixed[..8].copy_from_slice(&crate::format::slots::MAGIC);
        let c = crate::format::crc::crc32(&fixed[..28]);
        fixed[28..32].copy_from_slice(&c.to_le_bytes());
        if Header::parse(&fixed).is_ok() {
            let _ = open(&fixed, &[FUZZ_KEY], 3);
        }
    }
}

/// Parses `data` as a signed weight file and verifies it with
/// [`FUZZ_KEY`], and again with the trailer's magic and length made right
/// (so that the fuzzer reaches the key check), and its key id made
/// [`FUZZ_KEY`]'s (the signature check); whatever verifies is decoded.
/// Panics only on a bug.
pub fn signed(data: &[u8]) {
    use crate::format::signature::{split, verify, TRAILER_LEN};
    let check = |d: &[u8]| {
        if let Ok(s) = split(d) {
            assert_eq!(s.body.len() + TRAILER_LEN, d.len());
            assert_eq!(s.message.len() + 64, d.len());
        }
        if let Ok(s) = verify(d, &[FUZZ_KEY]) {
            let _ = Weights::from_bytes(s.body);
        }
    };
    check(data);
    let n = data.len();
    if n >= TRAILER_LEN {
        let mut fixed = data.to_vec();
        let at = n - TRAILER_LEN;
        fixed[at..at + 8].copy_from_slice(&crate::format::signature::MAGIC);
        fixed[at + 8..at + 12].copy_from_slice(&(at as u32).to_le_bytes());
        check(&fixed);
        // And as if by the trusted key: the signature check itself.
        fixed[at + 16..at + 24].copy_from_slice(&FUZZ_KEY[..8]);
        check(&fixed);
    }
}
