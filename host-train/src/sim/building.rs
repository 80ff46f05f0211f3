//! A simulated building: the Earth's field plus the fields of ferromagnetic
//! structures, and corridors as a graph.
//!
//! Steel is modelled by magnetic dipoles, each with an induced moment (along
//! the Earth's field, as soft iron magnetises) and a smaller permanent one:
//! pillars are vertical stacks of strong dipoles, walls with rebar are rows of
//! weak ones, the floor slab is a grid of weak ones, and a lift shaft is a
//! cluster of very strong ones. The field of a dipole of moment `m` (A m^2) at
//! offset `r` is `mu0/4pi (3 (m.r^) r^ - m) / |r|^3`; `mu0/4pi = 0.1 uT m / (A m^2) * m^3`.

use serde::{Deserialize, Serialize};

use super::rng::Rng;

/// `mu0 / 4 pi` in uT m^3 / (A m^2).
const MU0_4PI: f64 = 0.1;

/// One magnetic dipole.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Dipole {
    /// Position `[x, y, z]`, metres (x east, y north, z up; the floor at 0).
    pub pos: [f64; 3],
    /// Moment, A m^2.
    pub moment: [f64; 3],
}

/// What kind of structure a group of dipoles stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Structure {
    /// A steel or reinforced-concrete pillar.
    Pillar,
    /// A wall with rebar.
    Wall,
    /// The floor slab's rebar.
    Slab,
    /// A lift shaft.
    Lift,
    /// A steel door frame.
    Door,
}

/// The building.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Building {
    /// Seed it was made from.
    pub seed: u64,
    /// Floor size `[width, depth]`, metres.
    pub size: [f64; 2],
    /// The Earth's field in the world frame (x east, y north, z up), uT.
    pub earth: [f64; 3],
    /// Corridor graph nodes, metres.
    pub nodes: Vec<[f64; 2]>,
    /// Corridor graph edges (node indices).
    pub edges: Vec<(usize, usize)>,
    /// Structures and their dipoles.
    pub dipoles: Vec<(Structure, Dipole)>,
}

/// The Earth's field from intensity (uT), inclination and declination
/// (degrees; inclination positive downwards), in x east, y north, z up.
pub fn earth_field(intensity: f64, inclination_deg: f64, declination_deg: f64) -> [f64; 3] {
    let (i, d) = (inclination_deg.to_radians(), declination_deg.to_radians());
    let h = intensity * i.cos();
    [h * d.sin(), h * d.cos(), -intensity * i.sin()]
}

/// The largest floor side a building may have, metres.
pub const MAX_SIDE_M: f64 = 2000.0;

impl Building {
    /// Refuses a building that cannot be simulated or drawn (one read from
    /// a file), naming the field: sides not finite or outside 1 m to
    /// [`MAX_SIDE_M`], a non-finite Earth field, node or dipole, an edge to
    /// a node that does not exist.
    ///
    /// # Errors
    /// The first such field.
    pub fn check(&self) -> anyhow::Result<()> {
        use anyhow::bail;
        for (k, v) in self.size.iter().enumerate() {
            if !(v.is_finite() && (1.0..=MAX_SIDE_M).contains(v)) {
                bail!("size[{k}] = {v}: must be from 1 to {MAX_SIDE_M} m");
            }
        }
        if !self
            .earth
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 1000.0)
        {
            bail!("earth = {:?}: must be finite, at most 1000 uT", self.earth);
        }
        for (i, n) in self.nodes.iter().enumerate() {
            if !n.iter().all(|v| v.is_finite()) {
                bail!("nodes[{i}] = {n:?}: not finite");
            }
        }
        for (i, &(a, b)) in self.edges.iter().enumerate() {
            if a >= self.nodes.len() || b >= self.nodes.len() {
                bail!(
                    "edges[{i}] = ({a}, {b}): there are {} nodes",
                    self.nodes.len()
                );
            }
        }
        for (i, (_, d)) in self.dipoles.iter().enumerate() {
            if !d.pos.iter().chain(&d.moment).all(|v| v.is_finite()) {
                bail!("dipoles[{i}]: position or moment not finite");
            }
        }
        Ok(())
    }

    /// A building of corridors on a grid, its structures placed from `seed`.
    pub fn generate(seed: u64, size: [f64; 2], earth: [f64; 3]) -> Self {
        let mut rng = Rng::new(seed);
        let mut b = Building {
            seed,
            size,
            earth,
            nodes: Vec::new(),
            edges: Vec::new(),
            dipoles: Vec::new(),
        };
        // Corridors: 3 x 3 grid of junctions, inset 3 m from the walls.
        let xs = [3.0, size[0] / 2.0, size[0] - 3.0];
        let ys = [3.0, size[1] / 2.0, size[1] - 3.0];
        for &y in &ys {
            for &x in &xs {
                b.nodes.push([x, y]);
            }
        }
        for r in 0..3 {
            for c in 0..3 {
                let i = r * 3 + c;
                if c < 2 {
                    b.edges.push((i, i + 1));
                }
                if r < 2 {
                    b.edges.push((i, i + 3));
                }
            }
        }
        let unit_earth: Vec<f64> = {
            let n = earth.iter().map(|v| v * v).sum::<f64>().sqrt();
            earth.iter().map(|v| v / n).collect()
        };
        let mut add =
            |rng: &mut Rng, kind: Structure, pos: [f64; 3], induced: f64, permanent: f64| {
                let moment = [0, 1, 2].map(|k| induced * unit_earth[k] + permanent * rng.normal());
                b.dipoles.push((kind, Dipole { pos, moment }));
            };
        // Pillars beside the corridors, every ~6 m, stacks of 3 dipoles.
        let edges = b.edges.clone();
        let nodes = b.nodes.clone();
        for &(i, j) in &edges {
            let (p, q) = (nodes[i], nodes[j]);
            let len = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
            let (ux, uy) = ((q[0] - p[0]) / len, (q[1] - p[1]) / len);
            let (nx, ny) = (-uy, ux);
            let count = (len / 6.0).floor() as usize;
            for k in 1..count.max(1) {
                let s = k as f64 * len / count as f64 + rng.range(-0.8, 0.8);
                let side = if rng.uniform() < 0.5 { -1.0 } else { 1.0 } * rng.range(1.3, 2.0);
                let (x, y) = (p[0] + ux * s + nx * side, p[1] + uy * s + ny * side);
                let strength = rng.range(100.0, 400.0);
                for z in [0.4, 1.4, 2.4] {
                    add(
                        &mut rng,
                        Structure::Pillar,
                        [x, y, z],
                        strength,
                        0.3 * strength,
                    );
                }
            }
            // Walls with rebar along both sides: weak dipoles every metre.
            for side in [-1.6, 1.6] {
                let mut s = 0.5;
                while s < len {
                    let (x, y) = (p[0] + ux * s + nx * side, p[1] + uy * s + ny * side);
                    add(&mut rng, Structure::Wall, [x, y, 1.2], 15.0, 10.0);
                    s += 1.0;
                }
            }
            // A door frame somewhere along each corridor.
            let s = rng.range(0.2, 0.8) * len;
            let side = if rng.uniform() < 0.5 { -1.5 } else { 1.5 };
            add(
                &mut rng,
                Structure::Door,
                [p[0] + ux * s + nx * side, p[1] + uy * s + ny * side, 1.0],
                80.0,
                40.0,
            );
        }
        // Floor slab rebar: a 2 m grid just below the floor.
        let mut x = 1.0;
        while x < size[0] {
            let mut y = 1.0;
            while y < size[1] {
                add(&mut rng, Structure::Slab, [x, y, -0.15], 10.0, 25.0);
                y += 1.5;
            }
            x += 1.5;
        }
        // A lift shaft off the central junction.
        let c = nodes[4];
        let (lx, ly) = (c[0] + 2.8, c[1] + 2.8);
        for z in [-1.0, 0.5, 2.0, 3.5] {
            for (dx, dy) in [(-0.8, -0.8), (0.8, -0.8), (-0.8, 0.8), (0.8, 0.8)] {
                add(
                    &mut rng,
                    Structure::Lift,
                    [lx + dx, ly + dy, z],
                    1500.0,
                    500.0,
                );
            }
        }
        b
    }

    /// The field at `p` (metres), uT, world frame.
    pub fn field(&self, p: [f64; 3]) -> [f64; 3] {
        let mut b = self.earth;
        for (_, d) in &self.dipoles {
            let r = [p[0] - d.pos[0], p[1] - d.pos[1], p[2] - d.pos[2]];
            let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
            // Closer than 0.25 m the dipole model means nothing (the sensor
            // would be inside the steel): clamp.
            let r2 = r2.max(0.0625);
            let rn = r2.sqrt();
            let mr = (d.moment[0] * r[0] + d.moment[1] * r[1] + d.moment[2] * r[2]) / rn;
            let k = MU0_4PI / (r2 * rn);
            for i in 0..3 {
                b[i] += k * (3.0 * mr * r[i] / rn - d.moment[i]);
            }
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dipole_on_axis_field() {
        // On the axis of a dipole, B = 2 mu0/4pi m / r^3.
        let b = Building {
            seed: 0,
            size: [1.0, 1.0],
            earth: [0.0; 3],
            nodes: vec![],
            edges: vec![],
            dipoles: vec![(
                Structure::Pillar,
                Dipole {
                    pos: [0.0; 3],
                    moment: [0.0, 0.0, 100.0],
                },
            )],
        };
        let f = b.field([0.0, 0.0, 2.0]);
        assert!((f[2] - 2.0 * 0.1 * 100.0 / 8.0).abs() < 1e-9 && f[0].abs() < 1e-12);
        // In the equatorial plane, B = -mu0/4pi m / r^3.
        let f = b.field([2.0, 0.0, 0.0]);
        assert!((f[2] + 0.1 * 100.0 / 8.0).abs() < 1e-9);
    }

    #[test]
    fn earth_field_components() {
        let e = earth_field(48.0, 64.0, 0.0);
        assert!(e[0].abs() < 1e-12 && e[1] > 0.0 && e[2] < 0.0);
        assert!(((e[0].powi(2) + e[1].powi(2) + e[2].powi(2)).sqrt() - 48.0).abs() < 1e-9);
    }

    #[test]
    fn same_seed_same_building_and_anomalies_of_indoor_size() {
        let e = earth_field(48.0, 64.0, 3.0);
        let a = Building::generate(5, [40.0, 30.0], e);
        let b = Building::generate(5, [40.0, 30.0], e);
        assert_eq!(a.dipoles.len(), b.dipoles.len());
        assert_eq!(a.field([10.0, 3.0, 1.2]), b.field([10.0, 3.0, 1.2]));
        // Along the corridors the field departs from the Earth's by a few uT
        // to tens of uT, as measured indoors.
        let mut dev = Vec::new();
        for k in 0..200 {
            let x = 3.0 + k as f64 * 34.0 / 200.0;
            let f = a.field([x, 3.0, 1.2]);
            dev.push(
                ((f[0] - e[0]).powi(2) + (f[1] - e[1]).powi(2) + (f[2] - e[2]).powi(2)).sqrt(),
            );
        }
        dev.sort_by(f64::total_cmp);
        let median = dev[100];
        assert!(median > 1.0 && median < 30.0, "median anomaly {median} uT");
    }
}
