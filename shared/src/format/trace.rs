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
/// The layout version this code writes.
pub const VERSION: u16 = 2;
/// The oldest layout version this code reads: version 1 has no pressure
/// and no floor a sample ([`Sample::pressure`], [`Sample::floor`] read
/// `None`, [`TraceHeader::has_pressure`] false).
pub const OLDEST_VERSION: u16 = 1;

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
    /// Whether samples may carry the barometer's pressure (version 2).
    pub has_pressure: bool,
    /// Geodetic origin of the local east-north frame, where the recording's
    /// ground truth was in latitude/longitude.
    pub origin: Option<Geodetic>,
    /// Floor number, where known: the floor of the walk's first reference
    /// point (a walk that changes floors says so a sample, [`Sample::floor`]).
    pub floor: Option<i16>,
    /// Number of samples that follow.
    pub n_samples: u32,
}

/// Version 1's header: version 2's without `has_pressure`.
#[derive(Deserialize)]
struct HeaderV1<'a> {
    version: u16,
    source: &'a str,
    recording: &'a str,
    device: &'a str,
    sample_rate_hz: f32,
    t0: f64,
    frame: Frame,
    mag_unit: MagUnit,
    has_imu: bool,
    has_orientation: bool,
    has_position: bool,
    origin: Option<Geodetic>,
    floor: Option<i16>,
    n_samples: u32,
}

impl<'a> From<HeaderV1<'a>> for TraceHeader<'a> {
    fn from(h: HeaderV1<'a>) -> Self {
        TraceHeader {
            version: h.version,
            source: h.source,
            recording: h.recording,
            device: h.device,
            sample_rate_hz: h.sample_rate_hz,
            t0: h.t0,
            frame: h.frame,
            mag_unit: h.mag_unit,
            has_imu: h.has_imu,
            has_orientation: h.has_orientation,
            has_position: h.has_position,
            has_pressure: false,
            origin: h.origin,
            floor: h.floor,
            n_samples: h.n_samples,
        }
    }
}

/// Version 1's sample: version 2's without `pressure` and `floor`.
#[derive(Deserialize)]
struct SampleV1 {
    t: f32,
    acc: [f32; 3],
    gyro: [f32; 3],
    mag: [f32; 3],
    orientation: Option<[f32; 4]>,
    position: Option<[f32; 2]>,
}

impl From<SampleV1> for Sample {
    fn from(s: SampleV1) -> Self {
        Sample {
            t: s.t,
            acc: s.acc,
            gyro: s.gyro,
            mag: s.mag,
            orientation: s.orientation,
            position: s.position,
            pressure: None,
            floor: None,
        }
    }
}

/// Decodes a header of any version this code reads from the bytes after
/// the magic, with the bytes that follow it.
///
/// # Errors
/// [`TraceError::UnsupportedVersion`] (the version comes first, so an
/// unknown layout is named as such), [`TraceError::BadHeader`]; with
/// `Ok(Err(..))`, postcard's (the stream reads more on an unexpected end).
pub(crate) fn take_header(
    bytes: &[u8],
) -> Result<Result<(TraceHeader<'_>, &[u8]), postcard::Error>, TraceError> {
    let v = match postcard::take_from_bytes::<u16>(bytes) {
        Ok((v, _)) => v,
        Err(e) => return Ok(Err(e)),
    };
    if !(OLDEST_VERSION..=VERSION).contains(&v) {
        return Err(TraceError::UnsupportedVersion(v));
    }
    Ok(if v == 1 {
        postcard::take_from_bytes::<HeaderV1<'_>>(bytes).map(|(h, rest)| (h.into(), rest))
    } else {
        postcard::take_from_bytes::<TraceHeader<'_>>(bytes)
    })
}

/// Decodes one sample of layout `version`, with the bytes that follow it.
///
/// # Errors
/// postcard's.
pub(crate) fn take_sample(version: u16, bytes: &[u8]) -> postcard::Result<(Sample, &[u8])> {
    if version == 1 {
        postcard::take_from_bytes::<SampleV1>(bytes).map(|(s, rest)| (s.into(), rest))
    } else {
        postcard::take_from_bytes::<Sample>(bytes)
    }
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
    /// The barometer's pressure, hPa (version 2): the newest reading,
    /// interpolated onto the sample's time; `None` without a barometer.
    pub pressure: Option<f32>,
    /// The ground-truth floor at the sample (version 2), where the
    /// recording's reference points name floors: the floor of the
    /// reference point nearer in time.
    pub floor: Option<i16>,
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
                    "trace layout version {v} is not supported (this build reads {OLDEST_VERSION} to {VERSION})"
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
        let (header, rest) = take_header(after_magic)?.map_err(|_| TraceError::BadHeader)?;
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
        match take_sample(self.header.version, self.rest) {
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

/// A version 1 file, laid out as `docs/trace-format.md` gave it before
/// version 2 (no `has_pressure`; no `pressure` and `floor` a sample): what
/// the readers' tests read.
/// `samples` as a version 1 file reads them back: no pressure, no floor.
#[cfg(test)]
pub(crate) fn as_v1(samples: &[Sample]) -> std::vec::Vec<Sample> {
    samples
        .iter()
        .map(|s| Sample {
            pressure: None,
            floor: None,
            ..*s
        })
        .collect()
}

#[cfg(test)]
pub(crate) fn encode_v1(h: &TraceHeader<'_>, samples: &[Sample]) -> std::vec::Vec<u8> {
    #[derive(Serialize)]
    #[allow(clippy::type_complexity)]
    struct V1<'a>(
        u16,
        &'a str,
        &'a str,
        &'a str,
        f32,
        f64,
        Frame,
        MagUnit,
        bool,
        bool,
        bool,
        Option<Geodetic>,
        Option<i16>,
        u32,
    );
    let mut out = MAGIC.to_vec();
    out.extend(
        postcard::to_allocvec(&V1(
            1,
            h.source,
            h.recording,
            h.device,
            h.sample_rate_hz,
            h.t0,
            h.frame,
            h.mag_unit,
            h.has_imu,
            h.has_orientation,
            h.has_position,
            h.origin,
            h.floor,
            samples.len() as u32,
        ))
        .unwrap(),
    );
    for s in samples {
        out.extend(
            postcard::to_allocvec(&(s.t, s.acc, s.gyro, s.mag, s.orientation, s.position)).unwrap(),
        );
    }
    let crc = crate::format::crc::crc32(&out);
    out.extend(crc.to_le_bytes());
    out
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
            has_pressure: true,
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
                pressure: (k != 2).then_some(976.87 - 0.01 * k as f32),
                floor: Some(-(k as i16 / 3)),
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

    /// A version 1 file ([`encode_v1`]) reads with `has_pressure` false and every sample's pressure and
    /// floor `None`, the rest as written.
    #[test]
    fn version_1_files_still_read() {
        let want = samples();
        let out = encode_v1(&header(), &want);
        let mut r = TraceReader::new(&out).unwrap();
        let got_h = r.header().clone();
        assert_eq!(got_h.version, 1);
        assert!(!got_h.has_pressure);
        assert_eq!(
            TraceHeader {
                version: VERSION,
                has_pressure: true,
                ..got_h
            },
            TraceHeader {
                n_samples: 5,
                ..header()
            }
        );
        let got: std::vec::Vec<Sample> = r.by_ref().map(|s| s.unwrap()).collect();
        let v1 = as_v1(&want);
        assert_eq!(got, v1);
    }

    #[test]
    fn unknown_version_is_named() {
        let mut h = header();
        for v in [7, 0] {
            h.version = v;
            // Build by hand: encode() always writes VERSION.
            let mut out = MAGIC.to_vec();
            out.extend(postcard::to_allocvec(&h).unwrap());
            let crc = crate::format::crc::crc32(&out);
            out.extend(crc.to_le_bytes());
            assert_eq!(
                TraceReader::new(&out).unwrap_err(),
                TraceError::UnsupportedVersion(v)
            );
        }
    }
}
