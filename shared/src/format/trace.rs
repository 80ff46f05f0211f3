//! Recorded traces: the one input of the whole pipeline, on the host and on
//! the board. The byte layout is specified in `docs/trace-format.md`.
//!
//! A trace is `MAGIC | postcard(TraceHeader) | postcard(Sample) x n | CRC-32`,
//! where the CRC covers every byte before it. Samples are on one clock
//! (`t0 + k / sample_rate_hz`, stored per sample as an offset so that gaps
//! show), in SI units: acceleration in m/s^2 (specific force, +9.81 up at
//! rest), angular rate in rad/s, field in uT (or in the recording's own unit,
//! see [`MagUnit`]), in the device's frame unless [`Frame::World`].
//!
//! Reading borrows: the header's strings point into the buffer, and samples
//! are decoded one by one, so the board can walk a trace in flash or stream
//! it without copying it.

use serde::{Deserialize, Serialize};

use crate::format::crc::Crc32;

/// The first 8 bytes of every trace file.
pub const MAGIC: [u8; 8] = *b"MAGLOCTR";
/// The layout version this code reads and writes.
pub const VERSION: u16 = 1;

/// The frame the three-axis readings are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Frame {
    /// The sensor's own axes (Android's device frame): attitude is needed to
    /// bring the field into the world frame.
    Device,
    /// Already in a fixed world frame (x east, y north, z up, or the
    /// recording's fixed frame), as the Aalto robot data are.
    World,
}

/// The unit of the magnetometer values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MagUnit {
    /// Microtesla.
    MicroTesla,
    /// The sensor's own scale (Aalto's Trivisio: normalised to about 1).
    Arbitrary,
}

/// Latitude and longitude, in degrees (WGS-84), of the local frame's origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Geodetic {
    /// Latitude, degrees north.
    pub lat: f64,
    /// Longitude, degrees east.
    pub lon: f64,
}

/// What a trace holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceHeader<'a> {
    /// Layout version ([`VERSION`]).
    pub version: u16,
    /// The dataset or tool it came from (`ipin2023-track3`, `ilc2020`,
    /// `aalto-solin2018`, `magloc-sim`).
    pub source: &'a str,
    /// The recording's name (its file stem).
    pub recording: &'a str,
    /// The device or sensors (phone model, magnetometer name).
    pub device: &'a str,
    /// Samples per second of the common clock.
    pub sample_rate_hz: f32,
    /// Time of the clock's origin in the recording's own time base, seconds
    /// (IPIN: AppTimestamp; ILC: Unix time; Aalto: seconds from the start).
    pub t0: f64,
    /// Frame of `acc`, `gyro`, `mag`.
    pub frame: Frame,
    /// Unit of `mag`.
    pub mag_unit: MagUnit,
    /// Whether `acc` and `gyro` hold readings (false: zeros).
    pub has_imu: bool,
    /// Whether samples carry the device's own orientation.
    pub has_orientation: bool,
    /// Whether samples carry ground-truth positions.
    pub has_position: bool,
    /// Geodetic origin of the local east-north frame, where the recording's
    /// ground truth was in latitude/longitude.
    pub origin: Option<Geodetic>,
    /// Floor number, where known.
    pub floor: Option<i16>,
    /// Number of samples that follow.
    pub n_samples: u32,
}

impl TraceHeader<'_> {
    /// The header's own ranges: a positive, finite sample rate and a finite
    /// `t0`.
    ///
    /// # Errors
    /// [`TraceError::BadField`] naming the field.
    pub fn check_fields(&self) -> Result<(), TraceError> {
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(TraceError::BadField("sample_rate_hz"));
        }
        if !self.t0.is_finite() {
            return Err(TraceError::BadField("t0"));
        }
        Ok(())
    }
}

/// One synchronized sample.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Sample {
    /// Seconds since the header's `t0`.
    pub t: f32,
    /// Specific force, m/s^2.
    pub acc: [f32; 3],
    /// Angular rate, rad/s.
    pub gyro: [f32; 3],
    /// Magnetic field (see [`MagUnit`]).
    pub mag: [f32; 3],
    /// The recording device's own orientation, device to world, as a unit
    /// quaternion `[w, x, y, z]` (Android's rotation vector frame: x east,
    /// y north, z up).
    pub orientation: Option<[f32; 4]>,
    /// Ground-truth position `[x, y]` in metres in the trace's local frame.
    pub position: Option<[f32; 2]>,
}

/// Why a trace was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TraceError {
    /// The file does not start with [`MAGIC`].
    BadMagic,
    /// A layout version this code does not read.
    UnsupportedVersion(u16),
    /// The header could not be decoded.
    BadHeader,
    /// Sample `index` could not be decoded (truncated or corrupt).
    BadSample {
        /// 0-based index of the sample.
        index: u32,
    },
    /// The file ends before its CRC.
    Truncated,
    /// The CRC does not match the contents.
    BadCrc {
        /// CRC stored in the file.
        stored: u32,
        /// CRC of the contents.
        computed: u32,
    },
    /// Bytes remain between the last sample and the CRC.
    TrailingBytes,
    /// A header field is out of range (a non-positive sample rate, say).
    BadField(&'static str),
}

impl core::fmt::Display for TraceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TraceError::BadMagic => write!(f, "not a magloc trace (bad magic bytes)"),
            TraceError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "trace layout version {v} is not supported (this build reads {VERSION})"
                )
            }
            TraceError::BadHeader => write!(f, "trace header is malformed"),
            TraceError::BadSample { index } => {
                write!(f, "sample {index} is malformed or truncated")
            }
            TraceError::Truncated => write!(f, "trace is truncated"),
            TraceError::BadCrc { stored, computed } => {
                write!(
                    f,
                    "CRC mismatch: stored {stored:#010x}, contents give {computed:#010x}"
                )
            }
            TraceError::TrailingBytes => write!(f, "unexpected bytes after the last sample"),
            TraceError::BadField(name) => write!(f, "header field {name} is out of range"),
        }
    }
}

impl core::error::Error for TraceError {}

/// A trace being read from a byte buffer.
#[derive(Debug, Clone)]
pub struct TraceReader<'a> {
    header: TraceHeader<'a>,
    rest: &'a [u8],
    next: u32,
}

impl<'a> TraceReader<'a> {
    /// Checks the magic, the CRC and the header of `bytes`.
    ///
    /// # Errors
    /// [`TraceError::BadMagic`], [`TraceError::Truncated`],
    /// [`TraceError::BadCrc`], [`TraceError::UnsupportedVersion`],
    /// [`TraceError::BadHeader`], [`TraceError::BadField`].
    pub fn new(bytes: &'a [u8]) -> Result<Self, TraceError> {
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(TraceError::BadMagic);
        }
        if bytes.len() < MAGIC.len() + 4 {
            return Err(TraceError::Truncated);
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        let stored = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        let mut c = Crc32::new();
        c.update(body);
        let computed = c.finish();
        if stored != computed {
            return Err(TraceError::BadCrc { stored, computed });
        }
        let after_magic = &body[MAGIC.len()..];
        // The version comes first, so an unknown layout is named as such.
        let (version, _) =
            postcard::take_from_bytes::<u16>(after_magic).map_err(|_| TraceError::BadHeader)?;
        if version != VERSION {
            return Err(TraceError::UnsupportedVersion(version));
        }
        let (header, rest) = postcard::take_from_bytes::<TraceHeader<'a>>(after_magic)
            .map_err(|_| TraceError::BadHeader)?;
        header.check_fields()?;
        Ok(TraceReader {
            header,
            rest,
            next: 0,
        })
    }

    /// The header.
    pub fn header(&self) -> &TraceHeader<'a> {
        &self.header
    }

    /// The next sample; `None` after the last one.
    ///
    /// # Errors
    /// [`TraceError::BadSample`], and [`TraceError::TrailingBytes`] after the
    /// last sample when bytes remain.
    pub fn next_sample(&mut self) -> Option<Result<Sample, TraceError>> {
        if self.next == self.header.n_samples {
            if self.rest.is_empty() {
                return None;
            }
            self.rest = &[];
            return Some(Err(TraceError::TrailingBytes));
        }
        let index = self.next;
        match postcard::take_from_bytes::<Sample>(self.rest) {
            Ok((s, rest)) => {
                self.rest = rest;
                self.next += 1;
                Some(Ok(s))
            }
            Err(_) => {
                self.next = self.header.n_samples;
                self.rest = &[];
                Some(Err(TraceError::BadSample { index }))
            }
        }
    }
}

impl Iterator for TraceReader<'_> {
    type Item = Result<Sample, TraceError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_sample()
    }
}

/// Encodes a whole trace (host side).
///
/// `header.n_samples` is set from `samples`.
///
/// # Errors
/// postcard's, which for these types only happen on exhausted memory.
#[cfg(feature = "std")]
pub fn encode(
    header: &TraceHeader<'_>,
    samples: &[Sample],
) -> Result<std::vec::Vec<u8>, postcard::Error> {
    let mut h = header.clone();
    h.version = VERSION;
    h.n_samples = samples.len() as u32;
    let mut out = MAGIC.to_vec();
    out.extend(postcard::to_allocvec(&h)?);
    for s in samples {
        out.extend(postcard::to_allocvec(s)?);
    }
    let crc = crate::format::crc::crc32(&out);
    out.extend(crc.to_le_bytes());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> TraceHeader<'static> {
        TraceHeader {
            version: VERSION,
            source: "test",
            recording: "r1",
            device: "unit",
            sample_rate_hz: 50.0,
            t0: 12.5,
            frame: Frame::Device,
            mag_unit: MagUnit::MicroTesla,
            has_imu: true,
            has_orientation: false,
            has_position: true,
            origin: Some(Geodetic {
                lat: 49.46,
                lon: 11.11,
            }),
            floor: Some(0),
            n_samples: 0,
        }
    }

    fn samples() -> std::vec::Vec<Sample> {
        (0..5)
            .map(|k| Sample {
                t: k as f32 * 0.02,
                acc: [0.0, 0.0, 9.81],
                gyro: [0.01 * k as f32, 0.0, 0.0],
                mag: [20.0, -3.0, -40.0 + k as f32],
                orientation: None,
                position: Some([k as f32, 2.0]),
            })
            .collect()
    }

    #[test]
    fn round_trips() {
        let bytes = encode(&header(), &samples()).unwrap();
        let mut r = TraceReader::new(&bytes).unwrap();
        assert_eq!(r.header().n_samples, 5);
        assert_eq!(r.header().origin, header().origin);
        let got: std::vec::Vec<Sample> = r.by_ref().map(|s| s.unwrap()).collect();
        assert_eq!(got, samples());
    }

    #[test]
    fn every_corruption_is_refused() {
        let bytes = encode(&header(), &samples()).unwrap();
        for cut in 0..bytes.len() {
            assert!(
                TraceReader::new(&bytes[..cut]).is_err(),
                "truncated at {cut} accepted"
            );
        }
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            let ok =
                TraceReader::new(&b).map(|r| r.collect::<Result<std::vec::Vec<_>, _>>().is_ok());
            assert!(!matches!(ok, Ok(true)), "flip at byte {i} accepted");
        }
    }

    #[test]
    fn unknown_version_is_named() {
        let mut h = header();
        h.version = 7;
        // Build by hand: encode() always writes VERSION.
        let mut out = MAGIC.to_vec();
        out.extend(postcard::to_allocvec(&h).unwrap());
        let crc = crate::format::crc::crc32(&out);
        out.extend(crc.to_le_bytes());
        assert_eq!(
            TraceReader::new(&out).unwrap_err(),
            TraceError::UnsupportedVersion(7)
        );
    }
}
