//! Which site a model is for, and traces brought into its frame.
//!
//! A weight file (version 6) and a trained model carry the site their map was
//! surveyed at ([`SiteInfo`]: the survey traces' source and floor, the area
//! their ground truth covers) beside the geodetic origin of their frame.
//! Before a trace runs (`magloc predict`, `eval`, `qemu`), [`into_frame`]
//! brings its positions into the model's frame when both have an origin
//! (a walk imported on its own gets its own grid origin), and refuses by
//! name a trace from another source, or whose origin is kilometres away:
//! never positions on another site in silence.

use anyhow::{bail, Context as _, Result};
use serde::{Deserialize, Serialize};

use magloc_shared::format::trace::Geodetic;
use magloc_shared::format::weights::{Site, Weights};

use crate::import::OwnedTrace;

/// Farther than this between two frames' origins is another site.
pub const OTHER_SITE_M: f64 = 5_000.0;
/// Ground truth or a start this far outside the surveyed area is named.
pub const OUTSIDE_M: f32 = 100.0;

/// Where a map was surveyed ([`Site`], owned).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteInfo {
    /// The survey traces' source.
    pub source: String,
    /// Their floor, where they name one (the first trace's).
    pub floor: Option<i16>,
    /// `[min x, min y, max x, max y]` of their ground truth, metres.
    pub area: [f32; 4],
    /// The building's floors and their levels (the config's `[building]`;
    /// empty without one), written beside the site (version 12).
    #[serde(default)]
    pub floors: Vec<(i16, f32)>,
    /// The spread of the barometer's climb rate on the survey's walks, all
    /// on their floor (m/s; [`flat_climb_sigma`]), where the building's
    /// floors are named and the survey has pressure: steps on stairs
    /// (version 13).
    #[serde(default)]
    pub climb_sigma_mps: Option<f32>,
    /// Where the building's floors connect (the config's
    /// `[building] connectors`, metres in its frame; version 14).
    #[serde(default)]
    pub connectors: Vec<[f32; 2]>,
}

/// The spread (root mean square) of the barometer's climb rate over
/// walks `tr`, as the board computes it
/// ([`magloc_shared::pipeline::baro::Barometer::climb_mps`], each walk's
/// pressures taken at the board's rate as the host replays them); `None`
/// where no walk has a second of pressures to give one.
pub fn flat_climb_sigma(tr: &[OwnedTrace]) -> Option<f32> {
    use magloc_shared::board::sensors::{barometer_due, lps22hb, BAROMETER_RATE};
    let (mut sum, mut n) = (0.0f64, 0usize);
    for t in tr {
        let mut b = magloc_shared::pipeline::baro::Barometer::new();
        for (k, s) in t.samples.iter().enumerate() {
            let Some(p) = s.pressure else { continue };
            if barometer_due(k as u32, t.sample_rate_hz, BAROMETER_RATE.hz())
                && b.push(lps22hb::round_trip(p))
            {
                if let Some(v) = b.climb_mps() {
                    sum += f64::from(v) * f64::from(v);
                    n += 1;
                }
            }
        }
    }
    (n > 0).then(|| (sum / n as f64).sqrt() as f32)
}

impl SiteInfo {
    /// The site of survey traces `tr`: their source, floor and the
    /// bounding box of their ground truth.
    ///
    /// # Errors
    /// No trace, traces of several sources, or no ground truth.
    pub fn of_survey(tr: &[OwnedTrace]) -> Result<SiteInfo> {
        let first = tr.first().context("no survey recordings")?;
        if let Some(t) = tr.iter().find(|t| t.source != first.source) {
            bail!(
                "the survey mixes sources: {} is from {}, {} from {}",
                first.recording,
                first.source,
                t.recording,
                t.source
            );
        }
        let mut area = [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ];
        for p in tr
            .iter()
            .flat_map(|t| t.samples.iter().filter_map(|s| s.position))
        {
            area = [
                area[0].min(p[0]),
                area[1].min(p[1]),
                area[2].max(p[0]),
                area[3].max(p[1]),
            ];
        }
        if !area.iter().all(|v| v.is_finite()) {
            bail!("the survey has no ground truth: no area to say the map covers");
        }
        Ok(SiteInfo {
            source: first.source.clone(),
            floor: first.floor,
            area,
            floors: Vec::new(),
            climb_sigma_mps: None,
            connectors: Vec::new(),
        })
    }

    /// The borrowed form a weight file stores.
    pub fn view(&self) -> Site<'_> {
        Site {
            source: &self.source,
            floor: self.floor,
            area: self.area,
        }
    }

    /// The owned form of a weight file's.
    pub fn of(s: &Site<'_>) -> SiteInfo {
        SiteInfo {
            source: s.source.to_string(),
            floor: s.floor,
            area: s.area,
            floors: Vec::new(),
            climb_sigma_mps: None,
            connectors: Vec::new(),
        }
    }

    /// With the building's floors of `cfg` (its `[building]`), which must
    /// name the survey's floor.
    ///
    /// # Errors
    /// The building's levels', or a survey floor the building does not
    /// name (or a survey that names none).
    pub fn in_building(
        mut self,
        cfg: &crate::config::Config,
        tr: &[OwnedTrace],
    ) -> Result<SiteInfo> {
        let Some(b) = &cfg.building else {
            return Ok(self);
        };
        let floors = b.levels()?;
        match self.floor {
            Some(f) if floors.iter().any(|(g, _)| *g == f) => {}
            Some(f) => bail!(
                "building.floors: {:?} does not name the survey's floor {f}",
                b.floors
            ),
            None => bail!(
                "building: the survey's recordings name no floor, so the weight file cannot say which of the building's it maps"
            ),
        }
        self.floors = floors;
        self.climb_sigma_mps = flat_climb_sigma(tr);
        self.connectors = b.connectors()?;
        Ok(self)
    }

    /// The area, as messages give it.
    fn area_text(&self) -> String {
        let [x0, y0, x1, y1] = self.area;
        format!("x {x0:.1} to {x1:.1}, y {y0:.1} to {y1:.1} m")
    }

    fn describe(&self) -> String {
        match self.floor {
            Some(f) => format!("{} floor {f}", self.source),
            None => self.source.clone(),
        }
    }
}

/// `bytes`, a weight file, re-encoded to say it is for `site` (version 6),
/// and, where `site` names them, its building's floors (version 12) and
/// where they connect (version 14).
///
/// # Errors
/// A file that does not decode, or a site out of range.
pub fn stamp(bytes: &[u8], site: &SiteInfo) -> Result<Vec<u8>> {
    let mut w = Weights::from_bytes(bytes).map_err(|e| anyhow::anyhow!("{e}"))?;
    w.site = Some(site.view());
    let records = magloc_shared::pipeline::baro::Floors::encode(&site.floors);
    w.floors = (!site.floors.is_empty())
        .then_some(magloc_shared::pipeline::baro::Floors { records: &records });
    w.climb = site
        .climb_sigma_mps
        .filter(|_| w.floors.is_some())
        .map(|s| magloc_shared::pipeline::baro::Climb {
            flat_sigma_mps: s.clamp(0.001, 1.0),
        });
    let points = magloc_shared::format::weights::Connectors::encode(&site.connectors);
    w.connectors = (!site.connectors.is_empty() && w.floors.is_some())
        .then_some(magloc_shared::format::weights::Connectors { records: &points });
    w.version = w.layout_version();
    let out = w.to_bytes().context("encoding the weight file")?;
    Weights::from_bytes(&out)
        .map_err(|e| anyhow::anyhow!("the stamped file does not decode: {e}"))?;
    Ok(out)
}

/// A model's frame and site, as the checks need them.
#[derive(Debug, Clone)]
pub struct Frame {
    /// The model's name (its config's), for messages.
    pub name: String,
    /// The geodetic origin of its positions' frame.
    pub origin: Option<Geodetic>,
    /// Where its map was surveyed (None: a file from before version 6, or
    /// a model trained before it: nothing to check against).
    pub site: Option<SiteInfo>,
}

/// Brings `traces` into `frame` (in place) and refuses, naming the trace and
/// the model, a trace from another site: another source (unless
/// `any_site`), or an origin more than [`OTHER_SITE_M`] away. Returns the
/// lines to print, each with its `warning:` or `note:` (another floor,
/// ground truth far outside the surveyed area; a trace brought from its own
/// origin).
///
/// # Errors
/// A trace from another site, or a trace whose ground truth is in metres
/// with no origin while the model's frame has one.
pub fn into_frame(traces: &mut [OwnedTrace], frame: &Frame, any_site: bool) -> Result<Vec<String>> {
    let mut warnings = Vec::new();
    let hint = "pass --any-site to run it all the same";
    for t in traces.iter_mut() {
        if let Some(site) = &frame.site {
            if t.source != site.source && !any_site {
                bail!(
                    "{}: recorded by {}, but the model {} is a map of {}: another site ({hint})",
                    t.recording,
                    t.source,
                    frame.name,
                    site.describe()
                );
            }
            if let (Some(a), Some(b)) = (t.floor, site.floor) {
                if a != b {
                    warnings.push(format!(
                        "warning: {}: floor {a}, but the model {} is a map of floor {b}",
                        t.recording, frame.name
                    ));
                }
            }
        }
        match (t.origin, frame.origin) {
            (Some(to), Some(mo)) if to != mo => {
                let d = crate::geo::to_local(mo, to.lat, to.lon);
                let dist = d[0].hypot(d[1]);
                if dist > OTHER_SITE_M && !any_site {
                    bail!(
                        "{}: its frame's origin {:.6},{:.6} is {:.1} km from the model {}'s ({:.6},{:.6}): another site ({hint})",
                        t.recording,
                        to.lat,
                        to.lon,
                        dist / 1000.0,
                        frame.name,
                        mo.lat,
                        mo.lon
                    );
                }
                reproject(t, to, mo);
                warnings.push(format!(
                    "note: {}: positions brought from its own frame (origin {:.6},{:.6}) into the model's (origin {:.6},{:.6}): moved {:+.1} m east, {:+.1} m north",
                    t.recording, to.lat, to.lon, mo.lat, mo.lon, d[0], d[1]
                ));
            }
            (None, Some(mo)) if t.has_position => {
                let why = format!(
                    "{}: its ground truth is in metres with no geodetic origin, but the model {}'s positions are east and north of {:.6},{:.6}",
                    t.recording, frame.name, mo.lat, mo.lon
                );
                if !any_site {
                    bail!(
                        "{why}: import it with --origin {:.6},{:.6} ({hint})",
                        mo.lat,
                        mo.lon
                    );
                }
                warnings.push(format!(
                    "warning: {why}: its errors are against a truth in another frame"
                ));
            }
            _ => {}
        }
        if let Some(site) = &frame.site {
            let far = t
                .samples
                .iter()
                .filter_map(|s| s.position)
                .map(|p| site.view().distance_outside(p))
                .fold(0.0f32, f32::max);
            if far > OUTSIDE_M {
                warnings.push(format!(
                    "warning: {}: its ground truth lies up to {far:.0} m outside the area the model {} was surveyed over ({})",
                    t.recording,
                    frame.name,
                    site.area_text()
                ));
            }
        }
    }
    Ok(warnings)
}

/// Refuses a start position more than [`OUTSIDE_M`] outside the surveyed
/// area, naming the option.
///
/// # Errors
/// As said.
pub fn check_start(start: Option<[f32; 2]>, frame: &Frame) -> Result<()> {
    if let (Some(p), Some(site)) = (start, &frame.site) {
        let far = site.view().distance_outside(p);
        if far > OUTSIDE_M {
            bail!(
                "--start {},{}: {far:.0} m outside the area the model {} was surveyed over ({})",
                p[0],
                p[1],
                frame.name,
                site.area_text()
            );
        }
    }
    Ok(())
}

/// Moves every position of `t` from the frame at `from` into the frame at
/// `to` (through latitude and longitude), and makes `to` its origin.
/// Brings `t`'s positions and reference points from the frame of origin
/// `from` into the frame of origin `to` (and says `to` is its origin).
pub fn reproject(t: &mut OwnedTrace, from: Geodetic, to: Geodetic) {
    let map = |p: [f64; 2]| {
        let g = crate::geo::to_geodetic(from, p[0], p[1]);
        crate::geo::to_local(to, g.lat, g.lon)
    };
    for s in &mut t.samples {
        if let Some(p) = s.position {
            let q = map([p[0] as f64, p[1] as f64]);
            s.position = Some([q[0] as f32, q[1] as f32]);
        }
    }
    t.reference_points.map_values(map);
    t.origin = Some(to);
}
