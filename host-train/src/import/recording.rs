//! What every importer fills in and reads with: the options, a recording's
//! raw streams ([`Recording`], put onto one clock by
//! [`Recording::to_trace`]), the trace it becomes ([`OwnedTrace`]), the
//! malformed-line counts ([`Issues`]), and the text and number helpers the
//! parsers share.

use std::path::Path;

use anyhow::{bail, Context, Result};
use magloc_shared::format::trace::{self, Frame, Geodetic, MagUnit, Sample, TraceHeader};

use super::resample::{common_clock, Cursor, Stream};

/// How to import.
#[derive(Debug, Clone)]
pub struct Options {
    /// Rate of the common clock, Hz.
    pub rate: f64,
    /// Refuse a file at its first malformed line instead of skipping it.
    pub strict: bool,
    /// Origin of the local frame for lat/lon ground truth (default: the first
    /// file's first reference point on a 0.001 degree grid).
    pub origin: Option<Geodetic>,
    /// Take the uncalibrated magnetometer stream where the format has one (ILC).
    pub uncalibrated_mag: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rate: 50.0,
            strict: false,
            origin: None,
            uncalibrated_mag: false,
        }
    }
}

/// Lines that were skipped, by reason.
#[derive(Debug, Clone, Default)]
pub struct Issues {
    /// Number of malformed lines skipped.
    pub skipped: usize,
    /// The first few, as `file:line: why`.
    pub examples: Vec<String>,
    /// Readings dropped because their time went backwards.
    pub out_of_order: usize,
}

impl Issues {
    /// Records a malformed line; refuses it in strict mode.
    ///
    /// # Errors
    /// In strict mode, the line's error with the file and line number.
    pub fn malformed(
        &mut self,
        strict: bool,
        file: &Path,
        line: usize,
        why: impl std::fmt::Display,
    ) -> Result<()> {
        if strict {
            bail!("{}:{line}: {why}", file.display());
        }
        self.skipped += 1;
        if self.examples.len() < 5 {
            let name = file
                .file_name()
                .map(|f| f.to_string_lossy())
                .unwrap_or_default();
            self.examples.push(format!("{name}:{line}: {why}"));
        }
        Ok(())
    }
}

/// A parsed recording: raw streams in its own time base (seconds).
#[derive(Debug, Clone)]
pub struct Recording {
    /// Dataset name.
    pub source: String,
    /// Recording name (file stem).
    pub name: String,
    /// Device description.
    pub device: String,
    /// Frame of the readings.
    pub frame: Frame,
    /// Unit of the field.
    pub mag_unit: MagUnit,
    /// Floor, where known.
    pub floor: Option<i16>,
    /// Accelerometer, m/s^2.
    pub acc: Stream<3>,
    /// Gyroscope, rad/s.
    pub gyro: Stream<3>,
    /// Magnetometer.
    pub mag: Stream<3>,
    /// Device orientation, `[w, x, y, z]`, device to world (ENU).
    pub orientation: Stream<4>,
    /// Ground truth in metres (already local).
    pub positions: Stream<2>,
    /// Ground truth as `[lat, lon]` degrees (converted with the origin).
    pub geo_positions: Stream<2>,
    /// The floor of each reference point, where the recording names it,
    /// at the reference points' times.
    pub floors: Stream<1>,
    /// The barometer, hPa.
    pub pressure: Stream<1>,
    /// What the parser skipped.
    pub issues: Issues,
}

impl Recording {
    /// An empty recording.
    pub fn new(source: &str, name: &str, frame: Frame) -> Self {
        Recording {
            source: source.into(),
            name: name.into(),
            device: String::new(),
            frame,
            mag_unit: MagUnit::MicroTesla,
            floor: None,
            acc: Stream::default(),
            gyro: Stream::default(),
            mag: Stream::default(),
            orientation: Stream::default(),
            positions: Stream::default(),
            geo_positions: Stream::default(),
            floors: Stream::default(),
            pressure: Stream::default(),
            issues: Issues::default(),
        }
    }

    /// The origin this recording suggests for its lat/lon ground truth.
    pub fn default_origin(&self) -> Option<Geodetic> {
        self.geo_positions
            .v
            .first()
            .map(|p| crate::geo::grid_origin(p[0], p[1]))
    }

    /// Resamples the recording onto one clock of `rate` Hz.
    ///
    /// # Errors
    /// No magnetometer readings, or sensors whose time spans do not overlap.
    pub fn to_trace(&self, rate: f64, origin: Option<Geodetic>) -> Result<OwnedTrace> {
        let too_few = |name: &str, n: usize| {
            let dropped = self.issues.out_of_order;
            if dropped > 0 {
                anyhow::anyhow!(
                    "{}: {n} {name} reading(s) at distinct times, fewer than 2: {dropped} readings came at a time before the one they follow and were dropped, and readings at one repeated time count once (does the recording's clock run forwards?)",
                    self.name
                )
            } else {
                anyhow::anyhow!("{}: {n} {name} reading(s) at distinct times, fewer than 2 (readings at one repeated time count once)", self.name)
            }
        };
        if self.mag.len() < 2 {
            return Err(too_few("magnetometer", self.mag.len()));
        }
        let has_imu = !self.acc.is_empty() || !self.gyro.is_empty();
        let mut spans = vec![(self.mag.t[0], *self.mag.t.last().unwrap())];
        if has_imu {
            for (name, s) in [("accelerometer", &self.acc), ("gyroscope", &self.gyro)] {
                if s.len() < 2 {
                    return Err(too_few(name, s.len()));
                }
                spans.push((s.t[0], *s.t.last().unwrap()));
            }
        }
        let (t0, n) = common_clock(&spans, rate)
            .with_context(|| format!("{}: the sensors' time spans do not overlap", self.name))?;
        let origin = if self.geo_positions.is_empty() {
            None
        } else {
            Some(origin.or_else(|| self.default_origin()).unwrap())
        };
        let mut positions = self.positions.clone();
        if let Some(o) = origin {
            positions = Stream::default();
            for (t, p) in self.geo_positions.t.iter().zip(&self.geo_positions.v) {
                positions.push(*t, crate::geo::to_local(o, p[0], p[1]));
            }
        }
        let (mut acc, mut gyro, mut mag) = (
            Cursor::new(&self.acc),
            Cursor::new(&self.gyro),
            Cursor::new(&self.mag),
        );
        let mut ori = Cursor::new(&self.orientation);
        let mut pos = Cursor::new(&positions);
        let mut pressure = Cursor::new(&self.pressure);
        let mut floor = Cursor::new(&self.floors);
        let f = |v: [f64; 3]| v.map(|x| x as f32);
        let mut samples = Vec::with_capacity(n);
        for k in 0..n {
            let t = t0 + k as f64 / rate;
            let m = mag.at(t).expect("clock inside the magnetometer span");
            let (a, g) = if has_imu {
                (acc.at(t).expect("inside"), gyro.at(t).expect("inside"))
            } else {
                ([0.0; 3], [0.0; 3])
            };
            samples.push(Sample {
                t: (k as f64 / rate) as f32,
                acc: f(a),
                gyro: f(g),
                mag: f(m),
                orientation: ori.quat_at(t).map(|q| q.map(|x| x as f32)),
                position: pos.at(t).map(|p| p.map(|x| x as f32)),
                pressure: pressure.at(t).map(|p| p[0] as f32),
                // The reference points' floor (none outside their span),
                // or the recording's where it has no floor stream at all
                // (ILC: the floor its header names).
                floor: if self.floors.is_empty() {
                    self.floor
                } else {
                    floor.nearest(t).map(|f| f[0] as i16)
                },
            });
        }
        Ok(OwnedTrace {
            source: self.source.clone(),
            recording: self.name.clone(),
            device: self.device.clone(),
            sample_rate_hz: rate as f32,
            t0,
            frame: self.frame,
            mag_unit: self.mag_unit,
            has_imu,
            has_orientation: !self.orientation.is_empty(),
            has_position: !positions.is_empty(),
            has_pressure: !self.pressure.is_empty(),
            origin,
            floor: self.floor,
            samples,
            reference_points: positions,
        })
    }
}

/// A trace with owned strings, as the host builds and reads it.
#[derive(Debug, Clone)]
pub struct OwnedTrace {
    /// See [`TraceHeader::source`].
    pub source: String,
    /// See [`TraceHeader::recording`].
    pub recording: String,
    /// See [`TraceHeader::device`].
    pub device: String,
    /// See [`TraceHeader::sample_rate_hz`].
    pub sample_rate_hz: f32,
    /// See [`TraceHeader::t0`].
    pub t0: f64,
    /// See [`TraceHeader::frame`].
    pub frame: Frame,
    /// See [`TraceHeader::mag_unit`].
    pub mag_unit: MagUnit,
    /// See [`TraceHeader::has_imu`].
    pub has_imu: bool,
    /// See [`TraceHeader::has_orientation`].
    pub has_orientation: bool,
    /// See [`TraceHeader::has_position`].
    pub has_position: bool,
    /// See [`TraceHeader::has_pressure`].
    pub has_pressure: bool,
    /// See [`TraceHeader::origin`].
    pub origin: Option<Geodetic>,
    /// See [`TraceHeader::floor`].
    pub floor: Option<i16>,
    /// The samples.
    pub samples: Vec<Sample>,
    /// The ground-truth reference points the positions were interpolated
    /// from (local metres, recording time base); not stored in the file.
    pub reference_points: Stream<2>,
}

/// Samples with an axis outside the physical world, by sensor
/// ([`OwnedTrace::unphysical`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Unphysical {
    /// Magnetometer.
    pub mag: usize,
    /// Accelerometer.
    pub acc: usize,
    /// Gyroscope.
    pub gyro: usize,
}

impl Unphysical {
    /// Whether any sample has such an axis.
    pub fn any(&self) -> bool {
        self.mag + self.acc + self.gyro > 0
    }
}

impl std::fmt::Display for Unphysical {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "magnetometer {}, accelerometer {}, gyroscope {}",
            self.mag, self.acc, self.gyro
        )
    }
}

impl OwnedTrace {
    /// How many samples have an axis that is not finite or outside
    /// [`magloc_shared::limits`]'s physical ranges (the field's only where
    /// it is in uT): what the pipeline drops as implausible, host and board.
    pub fn unphysical(&self) -> Unphysical {
        use magloc_shared::limits::{ACC_AXIS_MS2, GYRO_AXIS_RADS};
        let ut = self.mag_unit == MagUnit::MicroTesla;
        let mut u = Unphysical::default();
        for s in &self.samples {
            u.mag += usize::from(!magloc_shared::limits::field_physical(&s.mag, ut));
            u.acc += usize::from(!ACC_AXIS_MS2.contains_all(&s.acc));
            u.gyro += usize::from(!GYRO_AXIS_RADS.contains_all(&s.gyro));
        }
        u
    }

    /// The walk played backwards: the same places in the opposite order,
    /// as a walker who retraces the recording would pass them. Samples in
    /// reverse order at mirrored times (`t' = T - t`, `T` the last sample's
    /// time), the gyroscope's rates negated (each rotation undone), every
    /// other reading, the orientation and the ground truth as they were at
    /// that place; the reference points mirrored the same way. The name gets
    /// `-backwards`.
    pub fn played_backwards(&self) -> OwnedTrace {
        let end = self.samples.last().map_or(0.0, |s| s.t);
        let samples = self
            .samples
            .iter()
            .rev()
            .map(|s| Sample {
                t: end - s.t,
                gyro: s.gyro.map(|g| -g),
                ..*s
            })
            .collect();
        // Reference points are in the recording's time base (t0 + t).
        let mut reference_points = Stream::default();
        let mirror = 2.0 * self.t0 + end as f64;
        for (t, v) in self
            .reference_points
            .t
            .iter()
            .zip(&self.reference_points.v)
            .rev()
        {
            reference_points.push(mirror - t, *v);
        }
        OwnedTrace {
            recording: format!("{}-backwards", self.recording),
            samples,
            reference_points,
            ..self.clone()
        }
    }

    /// The walk with the device turned round about the vertical, as a
    /// walker who faces the other way holds it: each sample's specific
    /// force and field turned by 180 degrees about the device's up axis
    /// (from `attitude`, one device-to-world quaternion a sample, as
    /// [`crate::attitude::turned_round`] gives it; the world's `z` for a
    /// world-frame trace), the orientation turned about the world's vertical, the
    /// angular rates as they were (a turned device turns alike), the ground
    /// truth as it was. With [`OwnedTrace::played_backwards`]: the same
    /// corridors walked the other way, facing the way walked, so that a
    /// compass says so. The name gets `-turned`.
    pub fn turned_round(&self, attitude: &[[f32; 4]]) -> OwnedTrace {
        let samples = self
            .samples
            .iter()
            .zip(
                attitude
                    .iter()
                    .chain(std::iter::repeat(&[1.0, 0.0, 0.0, 0.0])),
            )
            .map(|(s, q)| {
                let g = if self.frame == Frame::World {
                    [0.0, 0.0, 1.0]
                } else {
                    // The world's z in the device frame: the conjugate's
                    // rotation of (0, 0, 1).
                    let [w, x, y, z] = *q;
                    magloc_shared::pipeline::attitude::rotate(
                        magloc_shared::pipeline::attitude::quat([w, -x, -y, -z]),
                        [0.0, 0.0, 1.0],
                    )
                };
                let turn = |v: [f32; 3]| {
                    let d = 2.0 * (g[0] * v[0] + g[1] * v[1] + g[2] * v[2]);
                    [d * g[0] - v[0], d * g[1] - v[1], d * g[2] - v[2]]
                };
                Sample {
                    acc: turn(s.acc),
                    mag: turn(s.mag),
                    // (0, 0, 0, 1) * q: half a turn about the world's z.
                    orientation: s.orientation.map(|[w, x, y, z]| [-z, -y, x, w]),
                    ..*s
                }
            })
            .collect();
        OwnedTrace {
            recording: format!("{}-turned", self.recording),
            samples,
            ..self.clone()
        }
    }

    /// Whether a sample's field is physical in this trace's unit (in range
    /// where in uT, finite otherwise).
    pub fn field_physical(&self, s: &Sample) -> bool {
        magloc_shared::limits::field_physical(&s.mag, self.mag_unit == MagUnit::MicroTesla)
    }

    /// Removes the samples [`OwnedTrace::unphysical`] counts (for a summary
    /// or a picture of the rest) and says how many there were.
    pub fn drop_unphysical(&mut self) -> Unphysical {
        let u = self.unphysical();
        let ut = self.mag_unit == MagUnit::MicroTesla;
        self.samples
            .retain(|s| magloc_shared::limits::physical(&s.acc, &s.gyro, &s.mag, ut));
        u
    }

    /// The header, borrowing this trace's strings.
    pub fn header(&self) -> TraceHeader<'_> {
        TraceHeader {
            version: trace::VERSION,
            source: &self.source,
            recording: &self.recording,
            device: &self.device,
            sample_rate_hz: self.sample_rate_hz,
            t0: self.t0,
            frame: self.frame,
            mag_unit: self.mag_unit,
            has_imu: self.has_imu,
            has_orientation: self.has_orientation,
            has_position: self.has_position,
            has_pressure: self.has_pressure,
            origin: self.origin,
            floor: self.floor,
            n_samples: self.samples.len() as u32,
        }
    }

    /// Encodes the trace file.
    ///
    /// # Errors
    /// postcard's (out of memory).
    pub fn encode(&self) -> Result<Vec<u8>> {
        Ok(trace::encode(&self.header(), &self.samples)?)
    }

    /// Reads a trace file.
    ///
    /// # Errors
    /// The file cannot be read, or [`trace::TraceError`] with the path.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        Self::decode(&bytes).with_context(|| format!("{}", path.display()))
    }

    /// Decodes a trace file's bytes.
    ///
    /// # Errors
    /// [`trace::TraceError`].
    pub fn decode(bytes: &[u8]) -> Result<Self> {
        let mut r = trace::TraceReader::new(bytes)?;
        let h = r.header().clone();
        let samples = r.by_ref().collect::<Result<Vec<_>, _>>()?;
        Ok(OwnedTrace {
            source: h.source.into(),
            recording: h.recording.into(),
            device: h.device.into(),
            sample_rate_hz: h.sample_rate_hz,
            t0: h.t0,
            frame: h.frame,
            mag_unit: h.mag_unit,
            has_imu: h.has_imu,
            has_orientation: h.has_orientation,
            has_position: h.has_position,
            has_pressure: h.has_pressure,
            origin: h.origin,
            floor: h.floor,
            samples,
            reference_points: Stream::default(),
        })
    }

    /// Writes the trace file atomically.
    ///
    /// # Errors
    /// I/O errors with the path.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = self.encode()?;
        crate::atomic::write_atomically(path, |w| {
            w.write_all(&bytes)
                .with_context(|| format!("writing {}", path.display()))
        })
    }

    /// Writes the samples as CSV for people (one row per sample).
    ///
    /// # Errors
    /// I/O errors with the path.
    pub fn write_csv(&self, path: &Path) -> Result<()> {
        crate::atomic::write_atomically(path, |w| {
            let e = || format!("writing {}", path.display());
            writeln!(
                w,
                "t,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z,mag_x,mag_y,mag_z,q_w,q_x,q_y,q_z,x,y,pressure_hpa,floor"
            )
            .with_context(e)?;
            for s in &self.samples {
                let t = self.t0 + s.t as f64;
                let mut line = format!("{t:.4}");
                for v in s.acc.iter().chain(&s.gyro).chain(&s.mag) {
                    line.push_str(&format!(",{v}"));
                }
                match s.orientation {
                    Some(q) => q.iter().for_each(|v| line.push_str(&format!(",{v}"))),
                    None => line.push_str(",,,,"),
                }
                match s.position {
                    Some(p) => line.push_str(&format!(",{},{}", p[0], p[1])),
                    None => line.push_str(",,"),
                }
                line.push(',');
                if let Some(p) = s.pressure {
                    line.push_str(&p.to_string());
                }
                line.push(',');
                if let Some(f) = s.floor {
                    line.push_str(&f.to_string());
                }
                writeln!(w, "{line}").with_context(e)?;
            }
            Ok(())
        })
    }
}

/// A text recording's contents (invalid UTF-8 replaced, so a stray byte
/// cannot refuse the whole file) and its name (the file stem).
pub(crate) fn read_text(path: &Path) -> Result<(String, String)> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok((String::from_utf8_lossy(&bytes).into_owned(), name))
}

/// Checks that `v`, read from fields `first + 1`, `first + 2`, ... of a
/// line (1-based, as [`numbers`] names them), are in the physical range
/// `r` ([`magloc_shared::limits`]).
pub(crate) fn within(
    v: &[f64],
    r: magloc_shared::limits::Range,
    first: usize,
) -> std::result::Result<(), String> {
    match v.iter().position(|&x| !r.contains(x)) {
        Some(k) => Err(format!(
            "field {} is {}, outside the physical world ({r})",
            first + k + 1,
            v[k]
        )),
        None => Ok(()),
    }
}

/// A field as an error message shows it: quoted, and cut to its first 40
/// characters with its length where it is longer (a 20 MB line is not
/// echoed whole).
pub(crate) fn clip(f: &str) -> String {
    const MAX: usize = 40;
    match f.char_indices().nth(MAX) {
        None => format!("{f:?}"),
        Some((end, _)) => format!("{:?}... ({} bytes)", &f[..end], f.len()),
    }
}

/// Parses fields `first..first + N` of a line as finite numbers.
pub(crate) fn numbers<const N: usize>(
    fields: &[&str],
    first: usize,
) -> std::result::Result<[f64; N], String> {
    if fields.len() < first + N {
        return Err(format!(
            "{} fields, expected at least {}",
            fields.len(),
            first + N
        ));
    }
    let mut out = [0.0; N];
    for (k, o) in out.iter_mut().enumerate() {
        let f = fields[first + k].trim();
        *o = f
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("field {} is {}, not a number", first + k + 1, clip(f)))?;
    }
    Ok(out)
}
