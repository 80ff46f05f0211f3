//! `magloc export`: Quantize a trained model to int8 (calibrated on its
//! training windows) and write the weight file the board and `magloc predict`
//! run.

use std::path::PathBuf;

/// The arguments of `magloc export` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Model directory (from magloc train).
    #[arg(long)]
    pub model: PathBuf,
    /// Training config to calibrate on (default: the one stored with the model).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Training windows to calibrate on (evenly spread).
    #[arg(long, default_value_t = 2000)]
    pub windows: usize,
    /// Weight file to write (.mlw).
    #[arg(long)]
    pub output: PathBuf,
    /// Add the path filter's map, built from the config's training
    /// recordings with its `[filter]` parameters: the board then fuses
    /// the network with it.
    #[arg(long)]
    pub path_filter: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        model,
        config,
        windows,
        output,
        path_filter,
    } = args;
    run_export(&model, config.as_deref(), windows, &output, path_filter)
}

pub(crate) fn run_export(
    model: &std::path::Path,
    config: Option<&std::path::Path>,
    windows: usize,
    output: &std::path::Path,
    path_filter: bool,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::inference::Model;
    let m = Model::load(model)?;
    let cfg = match config {
        Some(p) => magloc_train::config::Config::read(p)?,
        None => m.saved.config.clone().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: model.json does not carry its training config (trained by an older magloc); give --config FILE",
                model.display()
            )
        })?,
    };
    let (tr, _) = magloc_train::training::load_split(&cfg)?;
    let spec = WindowSpec {
        features: m.saved.features.clone(),
        attitude: m.saved.attitude,
    };
    let ds = Dataset::build(&tr, &spec)?;
    let ranges = magloc_train::quantize::calibrate(&m, &ds, windows);
    eprintln!(
        "calibrated on {} of {} training windows: {ranges:?}",
        windows.min(ds.windows.len()),
        ds.windows.len()
    );
    let map = if path_filter {
        let pm = magloc_train::pathfilter::PathMap::build(&tr, m.saved.attitude, cfg.filter)?;
        eprintln!(
            "path filter: {} nodes from {} training recordings",
            pm.len(),
            tr.len()
        );
        Some(pm)
    } else {
        None
    };
    let bytes = magloc_train::quantize::export(&m, &ranges, map.as_ref().map(|p| p.view()))?;
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    magloc_train::atomic::write_atomically(output, |w| Ok(w.write_all(&bytes)?))?;
    let w = magloc_shared::weights::Weights::from_bytes(&bytes).expect("checked by export");
    let board = magloc_shared::locator::BoardLocator::new(w.clone());
    println!(
        "{}: {} bytes ({:.1} KiB; weights, biases and scales {:.1} KiB, budget 128 KiB); {}",
        output.display(),
        bytes.len(),
        bytes.len() as f64 / 1024.0,
        w.parameter_bytes() as f64 / 1024.0,
        match board {
            Ok(_) => "fits the board's buffers".to_string(),
            Err(e) => format!("does NOT fit the board: {e}"),
        }
    );
    Ok(())
}
