//! Pictures people look at before they trust a dataset (`magloc plot`): a
//! trace's ground-truth path coloured by the field magnitude, and a simulated
//! building's field map with its corridors and routes. PNG, via plotters.
//!
//! Text needs a font: DejaVu Sans is loaded from the system when it is there
//! (Debian's fonts-dejavu-core); without it the plots are drawn without
//! labels rather than failing.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, Result};
use plotters::prelude::*;

use crate::import::OwnedTrace;
use crate::sim::building::Building;

const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Registers a system font once; true when one was found.
fn font() -> bool {
    static FOUND: OnceLock<bool> = OnceLock::new();
    *FOUND.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart over `x` by `y` on `area`, with a caption and axis descriptions
/// when a font is available; `mesh` draws the grid lines too.
fn framed<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    desc: (&str, &str),
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    mesh: bool,
) -> Result<Chart<'a, 'b>, DrawingAreaErrorKind<<BitMapBackend<'b> as DrawingBackend>::ErrorType>> {
    let has_font = font();
    let mut b = ChartBuilder::on(area);
    b.margin(12);
    if has_font {
        b.caption(caption, ("sans-serif", 18))
            .x_label_area_size(32)
            .y_label_area_size(44);
    }
    let mut chart = b.build_cartesian_2d(x, y)?;
    if has_font {
        let mut m = chart.configure_mesh();
        m.x_desc(desc.0).y_desc(desc.1);
        if !mesh {
            m.disable_mesh();
        }
        m.draw()?;
    }
    Ok(chart)
}

/// A perceptual-ish colour map (dark blue, cyan, yellow, red) for `x` in [0, 1].
pub fn colour(x: f64) -> RGBColor {
    let x = x.clamp(0.0, 1.0);
    let stops = [
        (0.0, (20, 30, 120)),
        (0.35, (30, 170, 200)),
        (0.65, (240, 220, 60)),
        (1.0, (200, 30, 30)),
    ];
    for w in stops.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if x <= b {
            let t = (x - a) / (b - a);
            let l = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * t) as u8;
            return RGBColor(l(ca.0, cb.0), l(ca.1, cb.1), l(ca.2, cb.2));
        }
    }
    RGBColor(200, 30, 30)
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow!("drawing {}: {e}", path.display())
}

/// Draws a PNG into a temporary file beside `path` (the encoder goes by
/// the `.png` suffix), renamed over `path` only when the drawing is done:
/// an error, or a panic inside the backend, leaves no partial picture and
/// an existing `path` as it was.
fn atomic_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".magloc-")
        .suffix(".png")
        .tempfile_in(dir)
        .map_err(|e| {
            anyhow!(
                "{}: cannot create a file in {}: {e}",
                path.display(),
                dir.display()
            )
        })?;
    draw(tmp.path())?;
    // The temporary file is the owner's alone (0600); the picture gets a
    // new file's usual 0644.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
    }
    tmp.persist(path)
        .map_err(|e| anyhow!("writing {}: {}", path.display(), e.error))?;
    Ok(())
}

fn bounds(points: impl Iterator<Item = [f64; 2]>) -> Option<([f64; 2], [f64; 2])> {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo[0].is_finite()).then(|| {
        // Equal scales on both axes: a square window around the path.
        let half = 0.55 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1.0);
        let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        ([c[0] - half, c[1] - half], [c[0] + half, c[1] + half])
    })
}

/// Draws a trace's ground-truth path, each sample coloured by `|m|`.
///
/// # Errors
/// A trace without positions, or a drawing/encoding error naming the file.
pub fn trace_path(t: &OwnedTrace, path: &Path) -> Result<()> {
    atomic_png(path, |file| {
        let pts: Vec<([f64; 2], f64)> = t
            .samples
            .iter()
            .filter_map(|s| {
                let p = s.position?;
                let m = s
                    .mag
                    .iter()
                    .map(|v| (*v as f64).powi(2))
                    .sum::<f64>()
                    .sqrt();
                Some(([p[0] as f64, p[1] as f64], m))
            })
            .collect();
        let (lo, hi) = bounds(pts.iter().map(|p| p.0))
            .ok_or_else(|| anyhow!("{}: no ground-truth positions to draw", t.recording))?;
        // Colour scale over the 2nd-98th percentiles, so that one pass next to
        // a steel pillar does not wash out the rest of the walk.
        let mut mags: Vec<f64> = pts.iter().map(|p| p.1).collect();
        mags.sort_by(f64::total_cmp);
        let (mmin, mmax) = (
            mags[mags.len() / 50],
            mags[(mags.len() * 49 / 50).min(mags.len() - 1)],
        );
        let e = err(path);
        let root = BitMapBackend::new(file, (900, 760)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let (main, bar) = root.split_horizontally(820);
        let has_font = font();
        let mut chart = framed(
            &main,
            &format!("{}: ground truth coloured by |m|", t.recording),
            ("x (m)", "y (m)"),
            lo[0]..hi[0],
            lo[1]..hi[1],
            true,
        )
        .map_err(&e)?;
        let span = (mmax - mmin).max(1e-9);
        chart
            .draw_series(
                pts.iter()
                    .map(|(p, m)| Circle::new((p[0], p[1]), 2, colour((m - mmin) / span).filled())),
            )
            .map_err(&e)?;
        colour_bar(&bar, mmin, mmax, has_font).map_err(&e)?;
        root.present().map_err(&e)?;
        Ok(())
    })
}

fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lo: f64,
    hi: f64,
    text: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let (top, bottom) = (40i32, h as i32 - 40);
    for y in top..bottom {
        let x = 1.0 - (y - top) as f64 / (bottom - top) as f64;
        area.draw(&Rectangle::new([(10, y), (30, y + 1)], colour(x).filled()))?;
    }
    if text {
        let style = ("sans-serif", 13).into_font();
        area.draw(&Text::new(format!("{hi:.1}"), (4, top - 16), style.clone()))?;
        area.draw(&Text::new(
            format!("{lo:.1}"),
            (4, bottom + 4),
            style.clone(),
        ))?;
        area.draw(&Text::new("uT", (w as i32 / 2 - 8, h as i32 / 2), style))?;
    }
    Ok(())
}

/// Draws a simulated building's field magnitude at phone height (1.2 m),
/// its corridors, and the traces' paths.
///
/// # Errors
/// A drawing/encoding error naming the file.
pub fn field_map(b: &Building, traces: &[OwnedTrace], path: &Path) -> Result<()> {
    atomic_png(path, |file| {
        let e = err(path);
        let res = 0.25;
        let (nx, ny) = ((b.size[0] / res) as usize, (b.size[1] / res) as usize);
        let mut grid = vec![0.0; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let f = b.field([(i as f64 + 0.5) * res, (j as f64 + 0.5) * res, 1.2]);
                grid[j * nx + i] = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
            }
        }
        // Clip the colour scale to the 2nd-98th percentiles: next to the lift
        // the field is far out of the range that matters along the corridors.
        let mut sorted = grid.clone();
        sorted.sort_by(f64::total_cmp);
        let (lo, hi) = (sorted[sorted.len() / 50], sorted[sorted.len() * 49 / 50]);
        let root = BitMapBackend::new(file, (1000, 780)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let (main, bar) = root.split_horizontally(920);
        let has_font = font();
        let mut chart = framed(
            &main,
            &format!(
                "simulated building (seed {}): |B| at 1.2 m, corridors, routes",
                b.seed
            ),
            ("x east (m)", "y north (m)"),
            0.0..b.size[0],
            0.0..b.size[1],
            false,
        )
        .map_err(&e)?;
        chart
            .draw_series(
                (0..ny)
                    .flat_map(|j| (0..nx).map(move |i| (i, j)))
                    .map(|(i, j)| {
                        let (x, y) = (i as f64 * res, j as f64 * res);
                        Rectangle::new(
                            [(x, y), (x + res, y + res)],
                            colour((grid[j * nx + i] - lo) / (hi - lo)).filled(),
                        )
                    }),
            )
            .map_err(&e)?;
        for &(i, k) in &b.edges {
            let (p, q) = (b.nodes[i], b.nodes[k]);
            chart
                .draw_series(LineSeries::new(
                    [(p[0], p[1]), (q[0], q[1])],
                    WHITE.stroke_width(1),
                ))
                .map_err(&e)?;
        }
        for t in traces {
            let pts: Vec<(f64, f64)> = t
                .samples
                .iter()
                .step_by(10)
                .filter_map(|s| s.position.map(|p| (p[0] as f64, p[1] as f64)))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, BLACK.stroke_width(1)))
                .map_err(&e)?;
        }
        colour_bar(&bar, lo, hi, has_font).map_err(&e)?;
        root.present().map_err(&e)?;
        Ok(())
    })
}

/// The cumulative distribution of localisation errors.
///
/// # Errors
/// A drawing/encoding error naming the file.
pub fn error_cdf(ds: &crate::dataset::Dataset, pred: &[[f32; 2]], path: &Path) -> Result<()> {
    atomic_png(path, |file| {
        let mut d: Vec<f64> = ds
            .windows
            .iter()
            .zip(pred)
            .filter(|(w, _)| !w.target[0].is_nan())
            .map(|(w, p)| ((p[0] - w.target[0]) as f64).hypot((p[1] - w.target[1]) as f64))
            .collect();
        d.sort_by(f64::total_cmp);
        let max = d.last().copied().unwrap_or(1.0).max(1.0);
        let e = err(path);
        let root = BitMapBackend::new(file, (800, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let mut chart = framed(
            &root,
            "localisation error CDF",
            ("error (m)", "fraction of windows"),
            0.0..max,
            0.0..1.0,
            true,
        )
        .map_err(&e)?;
        let n = d.len().max(1) as f64;
        chart
            .draw_series(LineSeries::new(
                d.iter().enumerate().map(|(i, v)| (*v, (i + 1) as f64 / n)),
                BLUE.stroke_width(2),
            ))
            .map_err(&e)?;
        root.present().map_err(&e)?;
        Ok(())
    })
}

/// A place recogniser's reliability diagram: for each series (a name, its
/// bins, a colour), each non-empty bin's mean top probability against how
/// often its top region was right, beside the diagonal of a calibrated
/// recogniser.
///
/// # Errors
/// A drawing/encoding error naming the file.
pub fn reliability(
    series: &[(&str, &[crate::recognise::Bin], RGBColor)],
    path: &Path,
) -> Result<()> {
    atomic_png(path, |file| {
        let e = err(path);
        let root = BitMapBackend::new(file, (640, 640)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let mut chart = framed(
            &root,
            "place recogniser: reliability",
            ("top region's probability", "share right"),
            0.0..1.0,
            0.0..1.0,
            true,
        )
        .map_err(&e)?;
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (1.0, 1.0)],
                RGBColor(160, 160, 160).stroke_width(1),
            ))
            .map_err(&e)?;
        let has_font = font();
        for (name, bins, colour) in series {
            let pts: Vec<(f64, f64)> = bins
                .iter()
                .filter(|b| b.n > 0)
                .map(|b| (b.confidence, b.accuracy))
                .collect();
            let drawn = chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
                .map_err(&e)?;
            if has_font {
                let c = *colour;
                drawn.label(*name).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], c.stroke_width(2))
                });
            }
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, colour.filled())))
                .map_err(&e)?;
        }
        legend(&mut chart, path)?;
        root.present().map_err(&e)?;
        Ok(())
    })
}

/// A floor map's walkable cells inside `lo..hi`, as grey squares.
fn walkable_cells<'m>(
    floor: &'m magloc_shared::pipeline::floormap::FloorMap<'_>,
    lo: [f64; 2],
    hi: [f64; 2],
) -> impl Iterator<Item = Rectangle<(f64, f64)>> + 'm {
    let h = f64::from(floor.walk_cell_m);
    (0..floor.walk_cells())
        .filter(|i| floor.walkable_cell(*i))
        .filter_map(move |i| {
            let c = floor.walk_cell_centre(i);
            let (x, y) = (f64::from(c[0]), f64::from(c[1]));
            (x >= lo[0] && x <= hi[0] && y >= lo[1] && y <= hi[1]).then(|| {
                Rectangle::new(
                    [(x - h / 2.0, y - h / 2.0), (x + h / 2.0, y + h / 2.0)],
                    RGBColor(225, 225, 225).filled(),
                )
            })
        })
}

/// One moment of a walk for [`hypotheses`]: its time, the truth, the
/// estimate, and the particles `(x, y, weight)`.
pub type Moment = (f32, [f32; 2], [f32; 2], Vec<(f32, f32, f32)>);

/// The floor localiser's hypotheses at a few moments of a walk: one panel
/// each, the walkable cells grey, the particles blue (darker: heavier), the
/// truth black, the estimate red.
///
/// # Errors
/// A drawing/encoding error naming the file.
pub fn hypotheses(
    name: &str,
    moments: &[Moment],
    floor: &magloc_shared::pipeline::floormap::FloorMap<'_>,
    path: &Path,
) -> Result<()> {
    atomic_png(path, |file| {
        let e = err(path);
        let root = BitMapBackend::new(file, (1200, 1200)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let cols = 2usize;
        let rows = moments.len().div_ceil(cols).max(1);
        let panels = root.split_evenly((rows, cols));
        for (area, (t, truth, est, parts)) in panels.iter().zip(moments) {
            let pts = parts
                .iter()
                .map(|p| [f64::from(p.0), f64::from(p.1)])
                .chain(
                    [*truth, *est]
                        .into_iter()
                        .map(|p| [f64::from(p[0]), f64::from(p[1])]),
                )
                .filter(|p| p[0].is_finite() && p[1].is_finite());
            let (lo, hi) = bounds(pts).ok_or_else(|| anyhow!("nothing to draw"))?;
            let mut chart = framed(
                area,
                &format!("{name}, t = {t:.0} s"),
                ("x (m)", "y (m)"),
                lo[0]..hi[0],
                lo[1]..hi[1],
                true,
            )
            .map_err(&e)?;
            chart
                .draw_series(walkable_cells(floor, lo, hi))
                .map_err(&e)?;
            let wmax = parts.iter().map(|p| p.2).fold(0.0f32, f32::max).max(1e-12);
            chart
                .draw_series(parts.iter().map(|p| {
                    let a = 0.15 + 0.85 * f64::from(p.2 / wmax);
                    Circle::new((f64::from(p.0), f64::from(p.1)), 2, BLUE.mix(a).filled())
                }))
                .map_err(&e)?;
            chart
                .draw_series([
                    Circle::new(
                        (f64::from(truth[0]), f64::from(truth[1])),
                        6,
                        BLACK.filled(),
                    ),
                    Circle::new((f64::from(est[0]), f64::from(est[1])), 6, RED.filled()),
                ])
                .map_err(&e)?;
        }
        root.present().map_err(&e)?;
        Ok(())
    })
}

/// An estimate farther than this from the truth is marked on the paths.
pub const FAR_M: f64 = 2.0;

/// What [`predicted_paths`] draws the paths over.
#[derive(Clone, Copy)]
pub enum Backdrop<'a> {
    /// A blank grid.
    Blank,
    /// A floor map's walkable cells (the floor localiser's).
    Floor(&'a magloc_shared::pipeline::floormap::FloorMap<'a>),
    /// A simulated building's corridors.
    Building(&'a Building),
}

/// The simulator's corridors drawn this wide (its walkers keep within a
/// metre of a corridor's centre line).
const CORRIDOR_M: f64 = 2.0;

/// `chart`'s legend of its labelled series, upper right, where a font
/// is at hand.
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, path: &Path) -> Result<()> {
    if font() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(err(path))?;
    }
    Ok(())
}

/// Estimated (red) against true (black) paths of every trace, each walk's
/// start (a green dot) and the estimates more than [`FAR_M`] off (orange
/// crosses), with a legend, over `backdrop` (grey). Where the windows say
/// floors (the ground truth's, else the estimate's), one panel a floor,
/// side by side, each with that floor's windows.
///
/// # Errors
/// A drawing/encoding error naming the file.
pub fn predicted_paths(
    ds: &crate::dataset::Dataset,
    pred: &[[f32; 2]],
    backdrop: Backdrop<'_>,
    path: &Path,
) -> Result<()> {
    let floor_of = |i: usize| ds.windows[i].true_floor.or(ds.windows[i].floor);
    let mut floors: Vec<i16> = (0..ds.windows.len()).filter_map(floor_of).collect();
    floors.sort_unstable();
    floors.dedup();
    floors.reverse();
    atomic_png(path, |file| {
        let e = err(path);
        if floors.len() < 2 {
            let root = BitMapBackend::new(file, (820, 820)).into_drawing_area();
            root.fill(&WHITE).map_err(&e)?;
            paths_panel(
                &root,
                ds,
                pred,
                backdrop,
                "true and estimated paths",
                &|_| true,
                path,
            )?;
            root.present().map_err(&e)?;
            return Ok(());
        }
        let n = floors.len() as u32;
        let root = BitMapBackend::new(file, (820 * n, 820)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        for (panel, &f) in root.split_evenly((1, n as usize)).iter().zip(&floors) {
            let caption = format!("floor {f}: true and estimated paths");
            let keep = |i: usize| floor_of(i) == Some(f);
            paths_panel(panel, ds, pred, backdrop, &caption, &keep, path)?;
        }
        root.present().map_err(&e)?;
        Ok(())
    })
}

/// One panel of [`predicted_paths`]: the windows `keep` takes.
fn paths_panel(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    ds: &crate::dataset::Dataset,
    pred: &[[f32; 2]],
    backdrop: Backdrop<'_>,
    caption: &str,
    keep: &dyn Fn(usize) -> bool,
    path: &Path,
) -> Result<()> {
    let e = err(path);
    let pts = ds
        .windows
        .iter()
        .zip(pred)
        .enumerate()
        .filter(|(i, _)| keep(*i))
        .flat_map(|(_, (w, p))| [w.target, *p])
        .filter(|p| p[0].is_finite())
        .map(|p| [p[0] as f64, p[1] as f64]);
    let (lo, hi) = bounds(pts).ok_or_else(|| anyhow!("nothing to draw"))?;
    let mut chart = framed(
        root,
        caption,
        ("x (m)", "y (m)"),
        lo[0]..hi[0],
        lo[1]..hi[1],
        true,
    )
    .map_err(&e)?;
    let grey = RGBColor(225, 225, 225);
    match backdrop {
        Backdrop::Blank => {}
        Backdrop::Floor(f) => {
            chart.draw_series(walkable_cells(f, lo, hi)).map_err(&e)?;
        }
        Backdrop::Building(b) => {
            // The plot is square and about 760 pixels across its data.
            let px = (CORRIDOR_M * 760.0 / (hi[0] - lo[0])).round().max(2.0) as u32;
            chart
                .draw_series(b.edges.iter().map(|&(i, k)| {
                    let (p, q) = (b.nodes[i], b.nodes[k]);
                    PathElement::new([(p[0], p[1]), (q[0], q[1])], grey.stroke_width(px))
                }))
                .map_err(&e)?;
        }
    }
    let far = RGBColor(230, 130, 0);
    let start = RGBColor(0, 150, 60);
    for (k, tw) in ds.traces.iter().enumerate() {
        let pairs: Vec<((f64, f64), (f64, f64))> = tw
            .windows
            .iter()
            .filter(|&&i| keep(i))
            .map(|&i| (ds.windows[i].target, pred[i]))
            .filter(|(t, _)| t[0].is_finite())
            .map(|(t, p)| ((t[0] as f64, t[1] as f64), (p[0] as f64, p[1] as f64)))
            .collect();
        let truth = pairs.iter().map(|&(t, _)| t);
        let guess = pairs.iter().map(|&(_, p)| p).filter(|p| p.0.is_finite());
        let off = pairs
            .iter()
            .filter(|(t, p)| (t.0 - p.0).hypot(t.1 - p.1) > FAR_M)
            .map(|&(_, p)| p);
        // One legend entry a kind: the first walk's series carry the labels.
        let first = k == 0;
        let s = chart
            .draw_series(LineSeries::new(truth, BLACK.stroke_width(2)))
            .map_err(&e)?;
        if first {
            s.label("true path")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.stroke_width(2)));
        }
        let s = chart
            .draw_series(LineSeries::new(guess, RED.mix(0.6).stroke_width(1)))
            .map_err(&e)?;
        if first {
            s.label("estimate")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], RED.stroke_width(2)));
        }
        let s = chart
            .draw_series(off.map(|p| Cross::new(p, 3, far.stroke_width(1))))
            .map_err(&e)?;
        if first {
            s.label(format!("estimate more than {FAR_M} m off"))
                .legend(move |(x, y)| Cross::new((x + 9, y), 3, far.stroke_width(1)));
        }
        let s = chart
            .draw_series(
                pairs
                    .first()
                    .map(|&(t, _)| Circle::new(t, 5, start.filled())),
            )
            .map_err(&e)?;
        if first {
            s.label("start")
                .legend(move |(x, y)| Circle::new((x + 9, y), 5, start.filled()));
        }
    }
    legend(&mut chart, path)
}

/// A survey check's map ([`crate::workflow::survey::SurveyCheck`]): the
/// floor plan's walkable cells (grey; pink where no place is within
/// [`crate::workflow::survey::REACH_M`]) and the places, orange where one
/// walk alone went through, light blue two, dark blue three or more, with
/// a legend.
///
/// # Errors
/// A drawing/encoding error naming the file.
pub fn survey_map(check: &crate::workflow::survey::SurveyCheck, path: &Path) -> Result<()> {
    let places = &check.places.places;
    let mut pts: Vec<[f64; 2]> = places
        .iter()
        .map(|p| [f64::from(p.pos[0]), f64::from(p.pos[1])])
        .collect();
    if let Some(plan) = &check.plan {
        pts.extend(
            (0..plan.cells.len())
                .filter(|&i| plan.cells[i].0)
                .map(|i| plan.centre(i))
                .map(|c| [f64::from(c[0]), f64::from(c[1])]),
        );
    }
    let (lo, hi) = bounds(pts.into_iter()).ok_or_else(|| anyhow!("no place to draw"))?;
    atomic_png(path, |file| {
        let e = err(path);
        let root = BitMapBackend::new(file, (820, 820)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let mut chart = framed(
            &root,
            "the survey's places, by the walks through each",
            ("x (m)", "y (m)"),
            lo[0]..hi[0],
            lo[1]..hi[1],
            true,
        )
        .map_err(&e)?;
        if let Some(plan) = &check.plan {
            let h = f64::from(plan.cell_m) / 2.0;
            let cell = |i: usize, colour: RGBColor| {
                let c = plan.centre(i);
                let (x, y) = (f64::from(c[0]), f64::from(c[1]));
                Rectangle::new([(x - h, y - h), (x + h, y + h)], colour.filled())
            };
            let known = RGBColor(225, 225, 225);
            let unknown = RGBColor(250, 190, 200);
            chart
                .draw_series(
                    (0..plan.cells.len())
                        .filter(|&i| plan.cells[i] == (true, true))
                        .map(|i| cell(i, known)),
                )
                .map_err(&e)?
                .label("walkable, a place within reach")
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], known.filled())
                });
            chart
                .draw_series(
                    (0..plan.cells.len())
                        .filter(|&i| plan.cells[i] == (true, false))
                        .map(|i| cell(i, unknown)),
                )
                .map_err(&e)?
                .label(format!(
                    "walkable, no place within {} m",
                    crate::workflow::survey::REACH_M
                ))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], unknown.filled())
                });
        }
        let kinds = [
            (1u32, 1u32, RGBColor(230, 130, 0), "one walk"),
            (2, 2, RGBColor(110, 170, 230), "two walks"),
            (3, u32::MAX, RGBColor(20, 60, 160), "three walks or more"),
        ];
        for (from, to, colour, label) in kinds {
            chart
                .draw_series(
                    places
                        .iter()
                        .zip(&check.walks_through)
                        .filter(|(_, &n)| (from..=to).contains(&n.max(1)))
                        .map(|(p, _)| {
                            Circle::new(
                                (f64::from(p.pos[0]), f64::from(p.pos[1])),
                                3,
                                colour.filled(),
                            )
                        }),
                )
                .map_err(&e)?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 6, y), 3, colour.filled()));
        }
        legend(&mut chart, path)?;
        root.present().map_err(&e)?;
        Ok(())
    })
}

#[cfg(test)]
mod panel_tests {
    use super::*;
    use crate::dataset::{Dataset, TraceWindows, Window};

    fn window(k: usize, floor: Option<i16>) -> Window {
        Window {
            trace: 0,
            end: k,
            t: k as f64,
            target: [k as f32, 0.5 * k as f32],
            images: Vec::new(),
            levels: Vec::new(),
            cues: [0.0; magloc_shared::pipeline::motion::CUES],
            height_m: None,
            floor,
            true_floor: floor,
            unmapped: false,
        }
    }

    /// The windows' floors give one panel each, side by side; without
    /// floors, one square picture.
    #[test]
    fn paths_are_drawn_one_panel_a_floor() {
        let dir = tempfile::tempdir().unwrap();
        for (floors, width) in [
            (vec![None; 6], 820),
            (
                vec![Some(0), Some(0), Some(-1), Some(-1), Some(-2), Some(0)],
                3 * 820,
            ),
        ] {
            let windows: Vec<Window> = floors
                .iter()
                .enumerate()
                .map(|(k, f)| window(k, *f))
                .collect();
            let pred: Vec<[f32; 2]> = windows
                .iter()
                .map(|w| [w.target[0] + 0.5, w.target[1]])
                .collect();
            let ds = Dataset {
                traces: vec![TraceWindows {
                    name: "walk".into(),
                    t0: 0.0,
                    origin: None,
                    windows: (0..windows.len()).collect(),
                }],
                windows,
            };
            let p = dir.path().join(format!("paths{width}.png"));
            predicted_paths(&ds, &pred, Backdrop::Blank, &p).unwrap();
            let img = image::open(&p).unwrap();
            assert_eq!((img.width(), img.height()), (width, 820));
        }
    }
}
