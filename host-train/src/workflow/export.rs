//! `magloc export`: a trained model -> calibration -> int8 -> a weight file.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context as _;

use crate::dataset::{Dataset, WindowSpec};
use crate::inference::Model;

/// What to export (`magloc export`'s arguments).
#[derive(Debug, Clone, clap::Args)]
pub struct ExportOptions {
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

/// Quantizes a trained model into a weight file for the board (with the
/// path filter's map when `path_filter`), calibrated on up to `windows` of
/// the config's training windows; writes the file's summary to `summary`.
///
/// # Errors
/// The model's, the config's, the recordings', quantization's and the write's.
pub fn export(opts: &ExportOptions, summary: &mut dyn Write) -> anyhow::Result<()> {
    let (model, config, windows, output, path_filter) = (
        opts.model.as_path(),
        opts.config.as_deref(),
        opts.windows,
        opts.output.as_path(),
        opts.path_filter,
    );
    let m = Model::load(model)?;
    let cfg = match config {
        Some(p) => crate::config::Config::read(p)?,
        None => m.saved.config.clone().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: model.json does not carry its training config (trained by an older magloc); give --config FILE",
                model.display()
            )
        })?,
    };
    let (tr, _) = crate::split::load_split(&cfg)?;
    let spec = WindowSpec {
        features: m.saved.features.clone(),
        attitude: m.saved.attitude,
    };
    let ds = Dataset::build(&tr, &spec)?;
    let ranges = crate::quantize::calibrate(&m, &ds, windows);
    eprintln!(
        "calibrated on {} of {} training windows: {ranges:?}",
        windows.min(ds.windows.len()),
        ds.windows.len()
    );
    let map = if path_filter {
        let pm = crate::pathfilter::PathMap::build(&tr, m.saved.attitude, cfg.filter)?;
        eprintln!(
            "path filter: {} nodes from {} training recordings",
            pm.len(),
            tr.len()
        );
        Some(pm)
    } else {
        None
    };
    let bytes = crate::quantize::export(&m, &ranges, map.as_ref().map(|p| p.view()))?;
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    crate::atomic::write_atomically(output, |w| Ok(w.write_all(&bytes)?))?;
    let w = magloc_shared::format::weights::Weights::from_bytes(&bytes).expect("checked by export");
    let board = magloc_shared::pipeline::locator::BoardLocator::new(w.clone());
    writeln!(
        summary,
        "{}: {} bytes ({:.1} KiB; weights, biases and scales {:.1} KiB, budget 128 KiB); {}",
        output.display(),
        bytes.len(),
        bytes.len() as f64 / 1024.0,
        w.parameter_bytes() as f64 / 1024.0,
        match board {
            Ok(_) => "fits the board's buffers".to_string(),
            Err(e) => format!("does NOT fit the board: {e}"),
        }
    )?;
    Ok(())
}
