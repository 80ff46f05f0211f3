//! `magloc align`: Fit an alignment of a target sensor's field onto the
//! reference sensor's (pairs matched by position), and store it in a weight
//! file.

use super::args::{f32_in, f64_in, usize_in};

use std::path::PathBuf;

use magloc_train::import::Format;

/// The arguments of `magloc align` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Traces of the reference sensor (the map's), or raw recordings with --format.
    #[arg(long, num_args = 1.., required = true)]
    pub reference: Vec<PathBuf>,
    /// Traces of the target sensor.
    #[arg(long, num_args = 1.., required = true)]
    pub target: Vec<PathBuf>,
    /// Raw recording format (ipin, ilc, aalto).
    #[arg(long)]
    pub format: Option<Format>,
    /// linear (rotation, with offset and scale where the data ask) or deep.
    #[arg(long, default_value = "linear")]
    pub method: String,
    /// Common segment: target readings from this second of each trace...
    #[arg(long, default_value_t = 0.0, value_parser = f32_in(0.0, 1e6))]
    pub from: f32,
    /// ... to this one (the rest is held out for testing).
    #[arg(long, default_value_t = 60.0, value_parser = f32_in(0.0, 1e6))]
    pub to: f32,
    /// Common segment as a region X0,Y0,X1,Y1 (metres) instead of a time range.
    #[arg(long)]
    pub region: Option<String>,
    /// Largest distance between matched positions, metres.
    #[arg(long, default_value_t = 0.5, value_parser = f32_in(1e-3, 10.0))]
    pub epsilon: f32,
    /// Nearest reference readings considered per target reading.
    #[arg(long, default_value_t = 5, value_parser = usize_in(1, 100))]
    pub k: usize,
    /// Deep: epochs (the paper: 5000).
    #[arg(long, default_value_t = 300, value_parser = usize_in(1, 100_000))]
    pub epochs: usize,
    /// Deep: hidden width.
    #[arg(long, default_value_t = 32, value_parser = usize_in(1, 4096))]
    pub hidden: usize,
    /// Deep: peak of the cyclic learning rate (the cycle runs from a tenth of it).
    #[arg(long, default_value_t = 1e-3, value_parser = f64_in(1e-7, 1.0))]
    pub lr: f64,
    /// Weight file to add the alignment to.
    #[arg(long)]
    pub weights: PathBuf,
    /// Weight file to write (with the alignment); a report goes beside it (.json).
    #[arg(long)]
    pub output: PathBuf,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        reference,
        target,
        format,
        method,
        from,
        to,
        region,
        epsilon,
        k,
        epochs,
        hidden,
        lr,
        weights,
        output,
    } = args;
    run_align(
        &reference,
        &target,
        format,
        &method,
        from,
        to,
        region.as_deref(),
        epsilon,
        k,
        epochs,
        hidden,
        lr,
        &weights,
        &output,
    )
}

#[allow(clippy::too_many_arguments)]
fn run_align(
    reference: &[PathBuf],
    target: &[PathBuf],
    format: Option<Format>,
    method: &str,
    from: f32,
    to: f32,
    region: Option<&str>,
    epsilon: f32,
    k: usize,
    epochs: usize,
    hidden: usize,
    lr: f64,
    weights: &std::path::Path,
    output: &std::path::Path,
) -> anyhow::Result<()> {
    use magloc_train::align::{self, Segment};
    use magloc_train::inference::{read_inputs, QuantModel};
    let q = QuantModel::load(weights)?;
    let w = q.weights();
    let rate = w.sample_rate_hz as f64;
    let refs = read_inputs(reference, format, rate, w.origin)?;
    let tgts = read_inputs(target, format, rate, w.origin)?;
    let segment = match region {
        Some(r) => {
            let v: Vec<f32> = r
                .split(',')
                .map(|x| x.trim().parse::<f32>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--region {r:?}: expected X0,Y0,X1,Y1"))?;
            anyhow::ensure!(v.len() == 4, "--region {r:?}: expected X0,Y0,X1,Y1");
            Segment::Region([v[0], v[1], v[2], v[3]])
        }
        None => Segment::Time(from, to),
    };
    let method = match method {
        "linear" => align::Method::Linear,
        "deep" => align::Method::Deep { hidden, epochs, lr },
        m => anyhow::bail!("--method {m:?}: expected linear or deep"),
    };
    let a = align::align_weights(&w, &refs, &tgts, segment, k, epsilon, method)?;
    let (what, frame, bytes) = (&a.what, a.frame, &a.bytes);
    let (before, after) = (a.before, a.after);
    let (common, rest) = (a.common, a.held_out);
    println!(
        "{what}: field residual at matched positions (RMS): common segment {:.2} -> {:.2}, held out {:.2} -> {:.2} ({} / {} pairs)",
        before.0, after.0, before.1, after.1, common, rest
    );
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("creating the output folder {}: {e}", dir.display()))?;
    }
    magloc_train::atomic::write_atomically(output, |f| Ok(f.write_all(bytes)?))?;
    let report = serde_json::json!({
        "method": what, "frame": format!("{frame:?}"), "pairs_common": common, "pairs_held_out": rest,
        "epsilon_m": epsilon, "k": k,
        "residual_common": {"before": before.0, "after": after.0},
        "residual_held_out": {"before": before.1, "after": after.1},
    });
    let rp = output.with_extension("json");
    magloc_train::atomic::write_atomically(&rp, |f| {
        Ok(f.write_all(serde_json::to_string_pretty(&report)?.as_bytes())?)
    })?;
    eprintln!(
        "aligned weights -> {}, report -> {}",
        output.display(),
        rp.display()
    );
    Ok(())
}
