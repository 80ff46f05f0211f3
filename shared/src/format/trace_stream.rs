//! Reading a trace as a stream, in constant memory: for a board that reads
//! a trace larger than its RAM (the QEMU board reads recorded traces over
//! semihosting, a chunk at a time). The bytes are the format of
//! [`crate::format::trace`]; the CRC, which covers the whole file, is checked when
//! the last sample has been read.

use crate::format::crc::Crc32;
use crate::format::trace::{take_header, take_sample, Frame, MagUnit, Sample, TraceError, MAGIC};

/// What a stream needs of the header (its strings stay behind).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StreamHeader {
    /// Layout version.
    pub version: u16,
    /// Samples per second.
    pub sample_rate_hz: f32,
    /// Samples that follow.
    pub n_samples: u32,
    /// Frame of the readings.
    pub frame: Frame,
    /// Unit of the field.
    pub mag_unit: MagUnit,
    /// Whether `acc` and `gyro` hold readings (otherwise zeros).
    pub has_imu: bool,
    /// Whether samples carry positions.
    pub has_position: bool,
    /// Whether samples may carry the barometer's pressure.
    pub has_pressure: bool,
}

/// Why a stream stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StreamError<E> {
    /// The byte source failed.
    Read(E),
    /// The bytes are not a valid trace.
    Trace(TraceError),
}

impl<E: core::fmt::Debug> core::fmt::Display for StreamError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StreamError::Read(e) => write!(f, "reading the trace: {e:?}"),
            StreamError::Trace(e) => write!(f, "{e}"),
        }
    }
}

impl<E: core::fmt::Debug> core::error::Error for StreamError<E> {}

/// The stream, with a buffer of `N` bytes (at least the header's and one
/// sample's size; 512 is plenty).
#[derive(Debug)]
pub struct TraceStream<const N: usize> {
    buf: [u8; N],
    start: usize,
    end: usize,
    eof: bool,
    crc: Crc32,
    header: Option<StreamHeader>,
    next: u32,
}

impl<const N: usize> Default for TraceStream<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> TraceStream<N> {
    /// Nothing read yet.
    pub const fn new() -> Self {
        TraceStream {
            buf: [0; N],
            start: 0,
            end: 0,
            eof: false,
            crc: Crc32::new(),
            header: None,
            next: 0,
        }
    }

    /// Moves what is unread to the front and reads more; false at the end.
    fn fill<E>(
        &mut self,
        read: &mut impl FnMut(&mut [u8]) -> Result<usize, E>,
    ) -> Result<bool, StreamError<E>> {
        if self.eof {
            return Ok(false);
        }
        self.buf.copy_within(self.start..self.end, 0);
        self.end -= self.start;
        self.start = 0;
        if self.end == N {
            return Ok(false); // full: nothing more fits
        }
        let n = read(&mut self.buf[self.end..]).map_err(StreamError::Read)?;
        if n == 0 {
            self.eof = true;
            return Ok(false);
        }
        self.end += n;
        Ok(true)
    }

    fn consume(&mut self, n: usize) {
        self.crc.update(&self.buf[self.start..self.start + n]);
        self.start += n;
    }

    /// Reads and checks the magic and the header (once; later calls return
    /// it again).
    ///
    /// # Errors
    /// [`TraceError::BadMagic`], [`TraceError::UnsupportedVersion`],
    /// [`TraceError::BadHeader`], [`TraceError::BadField`], the source's.
    pub fn header<E>(
        &mut self,
        mut read: impl FnMut(&mut [u8]) -> Result<usize, E>,
    ) -> Result<StreamHeader, StreamError<E>> {
        if let Some(h) = self.header {
            return Ok(h);
        }
        let bad = |e| Err(StreamError::Trace(e));
        while self.end - self.start < MAGIC.len() {
            if !self.fill(&mut read)? {
                return bad(TraceError::BadMagic);
            }
        }
        if self.buf[self.start..self.start + MAGIC.len()] != MAGIC {
            return bad(TraceError::BadMagic);
        }
        self.consume(MAGIC.len());
        loop {
            let avail = &self.buf[self.start..self.end];
            match take_header(avail) {
                Err(e) => return bad(e),
                Ok(Ok((h, rest))) => {
                    if let Err(e) = h.check_fields() {
                        return bad(e);
                    }
                    let info = StreamHeader {
                        version: h.version,
                        sample_rate_hz: h.sample_rate_hz,
                        n_samples: h.n_samples,
                        frame: h.frame,
                        mag_unit: h.mag_unit,
                        has_imu: h.has_imu,
                        has_position: h.has_position,
                        has_pressure: h.has_pressure,
                    };
                    let used = avail.len() - rest.len();
                    self.consume(used);
                    self.header = Some(info);
                    return Ok(info);
                }
                Ok(Err(postcard::Error::DeserializeUnexpectedEnd)) => {
                    if !self.fill(&mut read)? {
                        return bad(TraceError::BadHeader);
                    }
                }
                Ok(Err(_)) => return bad(TraceError::BadHeader),
            }
        }
    }

    /// The next sample; `None` after the last, once the CRC has been checked.
    ///
    /// # Errors
    /// [`TraceError::BadSample`] (by index), [`TraceError::Truncated`],
    /// [`TraceError::BadCrc`], [`TraceError::TrailingBytes`], the header's
    /// (when not read yet), the source's.
    pub fn next_sample<E>(
        &mut self,
        mut read: impl FnMut(&mut [u8]) -> Result<usize, E>,
    ) -> Result<Option<Sample>, StreamError<E>> {
        let h = self.header(&mut read)?;
        if self.next == h.n_samples {
            while self.end - self.start < 4 {
                if !self.fill(&mut read)? {
                    return Err(StreamError::Trace(TraceError::Truncated));
                }
            }
            let b = &self.buf[self.start..self.start + 4];
            let stored = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            let computed = self.crc.finish();
            self.start += 4;
            self.next += 1; // the CRC is checked once
            if stored != computed {
                return Err(StreamError::Trace(TraceError::BadCrc { stored, computed }));
            }
            if self.start < self.end || self.fill(&mut read)? {
                return Err(StreamError::Trace(TraceError::TrailingBytes));
            }
            return Ok(None);
        }
        if self.next > h.n_samples {
            return Ok(None);
        }
        loop {
            let avail = &self.buf[self.start..self.end];
            match take_sample(h.version, avail) {
                Ok((s, rest)) => {
                    let used = avail.len() - rest.len();
                    self.consume(used);
                    self.next += 1;
                    return Ok(Some(s));
                }
                Err(postcard::Error::DeserializeUnexpectedEnd) => {
                    if !self.fill(&mut read)? {
                        return Err(StreamError::Trace(TraceError::BadSample {
                            index: self.next,
                        }));
                    }
                }
                Err(_) => {
                    return Err(StreamError::Trace(TraceError::BadSample {
                        index: self.next,
                    }))
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::trace::{encode, TraceHeader, TraceReader, VERSION};
    use std::vec::Vec;

    fn trace() -> Vec<u8> {
        let h = TraceHeader {
            version: VERSION,
            source: "test",
            recording: "stream",
            device: "none",
            sample_rate_hz: 50.0,
            t0: 12.5,
            frame: Frame::Device,
            mag_unit: MagUnit::MicroTesla,
            has_imu: true,
            has_orientation: false,
            has_position: true,
            has_pressure: true,
            origin: None,
            floor: None,
            n_samples: 0,
        };
        let samples: Vec<Sample> = (0..300)
            .map(|k| Sample {
                t: k as f32 * 0.02,
                acc: [k as f32, 1.0, 9.8],
                gyro: [0.0, 0.1, k as f32 * 0.01],
                mag: [20.0, -3.0, k as f32],
                orientation: None,
                position: (k % 3 == 0).then_some([k as f32, -1.0]),
                pressure: (k % 5 != 0).then_some(1013.25 - k as f32 * 0.001),
                floor: (k > 100).then_some(-1),
            })
            .collect();
        encode(&h, &samples).unwrap()
    }

    fn chunks<'a>(bytes: &'a [u8], size: usize) -> impl FnMut(&mut [u8]) -> Result<usize, ()> + 'a {
        let mut at = 0;
        move |out: &mut [u8]| {
            let n = size.min(out.len()).min(bytes.len() - at);
            out[..n].copy_from_slice(&bytes[at..at + n]);
            at += n;
            Ok(n)
        }
    }

    #[test]
    fn streams_what_the_reader_reads() {
        let bytes = trace();
        let want: Vec<Sample> = TraceReader::new(&bytes)
            .unwrap()
            .map(|s| s.unwrap())
            .collect();
        for size in [1, 7, 64, 4096] {
            let mut s: TraceStream<256> = TraceStream::new();
            let mut read = chunks(&bytes, size);
            assert_eq!(s.header(&mut read).unwrap().n_samples, 300);
            let mut got = Vec::new();
            while let Some(x) = s.next_sample(&mut read).unwrap() {
                got.push(x);
            }
            assert_eq!(got, want, "chunks of {size}");
        }
    }

    #[test]
    fn streams_a_version_1_file() {
        let bytes = trace();
        let r = TraceReader::new(&bytes).unwrap();
        let h = r.header().clone();
        let samples: Vec<Sample> = r.map(|s| s.unwrap()).collect();
        let v1 = crate::format::trace::encode_v1(&h, &samples);
        let mut s: TraceStream<256> = TraceStream::new();
        let mut read = chunks(&v1, 13);
        let got_h = s.header(&mut read).unwrap();
        assert_eq!((got_h.version, got_h.has_pressure), (1, false));
        let mut got = Vec::new();
        while let Some(x) = s.next_sample(&mut read).unwrap() {
            got.push(x);
        }
        let want = crate::format::trace::as_v1(&samples);
        assert_eq!(got, want);
    }

    #[test]
    fn corruption_and_truncation_are_refused() {
        let bytes = trace();
        let run = |b: &[u8]| -> Result<usize, StreamError<()>> {
            let mut s: TraceStream<256> = TraceStream::new();
            let mut read = chunks(b, 100);
            let mut n = 0;
            while s.next_sample(&mut read)?.is_some() {
                n += 1;
            }
            Ok(n)
        };
        assert_eq!(run(&bytes), Ok(300));
        for cut in [0, 5, 9, 30, bytes.len() / 2, bytes.len() - 1] {
            assert!(run(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        for at in [3, bytes.len() / 3, bytes.len() - 2] {
            let mut b = bytes.clone();
            b[at] ^= 0x10;
            assert!(run(&b).is_err(), "flip at {at}");
        }
        let mut b = bytes.clone();
        b.push(0);
        assert_eq!(run(&b), Err(StreamError::Trace(TraceError::TrailingBytes)));
    }
}
