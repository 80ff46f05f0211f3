//! `magloc simulate`: a building, its walks, their traces and plots.

/// Simulates a building and its walks into `output` (traces, and plots
/// with `plot`); the summary goes to stderr. Returns the building, for
/// pictures drawn over its corridors.
///
/// # Errors
/// The writes'.
pub fn simulate(
    cfg: &crate::sim::Config,
    output: &std::path::Path,
    plot: bool,
) -> anyhow::Result<crate::sim::building::Building> {
    let start = std::time::Instant::now();
    let sim = crate::sim::simulate(cfg);
    let paths = crate::sim::write(&sim, output)?;
    let n: usize = sim.traces.iter().map(|t| t.samples.len()).sum();
    eprintln!(
        "building: {:.0} x {:.0} m, {} dipoles, {} corridor segments; {} traces, {} samples ({:.1} s of recording) in {:.2} s",
        sim.building.size[0],
        sim.building.size[1],
        sim.building.dipoles.len(),
        sim.building.edges.len(),
        sim.traces.len(),
        n,
        n as f64 / cfg.rate,
        start.elapsed().as_secs_f64()
    );
    if !sim.floors.is_empty() {
        eprintln!(
            "  {} floors {:.1} m apart, each its own steel; a lift off the central junction; each walker rides it once",
            sim.floors.len(),
            sim.floor_height_m
        );
    }
    for p in &paths {
        eprintln!("  {}", p.display());
    }
    if plot {
        let map = output.join("field-map.png");
        crate::plot::field_map(&sim.building, &sim.traces, &map)?;
        eprintln!("  {}", map.display());
        for (t, p) in sim.traces.iter().zip(&paths) {
            let png = p.with_extension("png");
            crate::plot::trace_path(t, &png)?;
            eprintln!("  {}", png.display());
        }
    }
    Ok(sim.building)
}
