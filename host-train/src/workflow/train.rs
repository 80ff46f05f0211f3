//! `magloc train`: train -> evaluate -> fuse -> save -> report.

use std::io::Write;
use std::path::PathBuf;

use burn::module::Module as _;

use crate::dataset::{Dataset, WindowSpec};
use crate::eval::Errors;
use crate::inference::{predict, Deploy};
use crate::split::load_split;

/// What to train, and the config's values to override (`magloc train`'s
/// arguments).
#[derive(Debug, Clone, clap::Args)]
pub struct TrainOptions {
    /// The config.
    #[arg(long)]
    pub config: PathBuf,
    /// Output directory (model, metadata, report).
    #[arg(long)]
    pub output: PathBuf,
    /// Override the config's number of epochs.
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=100_000))]
    pub epochs: Option<usize>,
    /// Override the config's channel set (1, 3, 9, 12; 0: levels only).
    #[arg(long)]
    pub channels: Option<usize>,
    /// Override: use level channels or not.
    #[arg(long)]
    pub levels: Option<bool>,
    /// Override the model kind (gru, fc, landmarks).
    #[arg(long)]
    pub kind: Option<crate::model::ModelKind>,
    /// Override: feed the GRU the IMU's motion cues or not.
    #[arg(long)]
    pub motion: Option<bool>,
    /// Override: the GRU carries its state from window to window (one step
    /// an update) or re-runs its last `max_steps` windows (the paper's).
    #[arg(long)]
    pub carry: Option<bool>,
    /// Override: deploy the paper's GRU as a pair of carried states
    /// restarted in turn every RESTART windows (two steps an update; 0:
    /// re-run the last `max_steps` windows).
    #[arg(long)]
    pub restart: Option<usize>,
    /// Continue from OUTPUT/checkpoint (written after every epoch).
    #[arg(long)]
    pub resume: bool,
}

/// Trains the model a config describes, evaluates it on the config's
/// validation recordings in the deployable mode (and fused with the path
/// filter, for a CNN+GRU), saves it and its report into `opts.output`, and
/// writes the summary to `summary` (progress goes to stderr).
///
/// # Errors
/// The config's, the recordings', training's and the writes'.
pub fn train(opts: &TrainOptions, summary: &mut dyn Write) -> anyhow::Result<()> {
    let output = opts.output.as_path();
    let mut cfg = crate::config::Config::read(&opts.config)?;
    if let Some(e) = opts.epochs {
        cfg.train.epochs = e;
    }
    if let Some(c) = opts.channels {
        cfg.features.channels = c;
    }
    if let Some(l) = opts.levels {
        cfg.features.levels = l;
    }
    if let Some(k) = opts.kind {
        cfg.model.kind = k;
    }
    if let Some(m) = opts.motion {
        cfg.features.motion = m;
    }
    if let Some(c) = opts.carry {
        cfg.model.carry = c;
    }
    if let Some(r) = opts.restart {
        cfg.model.restart = r;
    }
    cfg.check()?;
    let mut spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    if cfg.features.channels == 0 {
        spec.features.transforms.clear();
    }
    let (tr, te) = load_split(&cfg)?;
    let build_spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    let train_ds = if cfg.train.reverse {
        Dataset::build_augmented(&tr, &build_spec)?
    } else {
        Dataset::build(&tr, &build_spec)?
    };
    let test_ds = Dataset::build(&te, &build_spec)?;
    let landmarks = if cfg.model.kind == crate::model::ModelKind::Landmarks {
        let l = crate::landmarks::find(&tr, crate::landmarks::Params::default());
        eprintln!("{} landmarks in the training traces", l.len());
        l
    } else {
        Vec::new()
    };
    eprintln!(
        "{}: {} training windows from {} traces, {} validation windows from {} traces",
        cfg.name,
        train_ds.windows.len(),
        tr.len(),
        test_ds.windows.len(),
        te.len()
    );
    let out = crate::training::train(
        &cfg.model,
        &cfg.train,
        &spec,
        cfg.features.levels,
        cfg.features.motion,
        &train_ds,
        &test_ds,
        true,
        Some(&output.join("checkpoint")),
        opts.resume,
        &landmarks,
    )?;
    let device = burn::tensor::Device::default();
    let truth: Vec<[f32; 2]> = test_ds.windows.iter().map(|w| w.target).collect();
    let starts = Deploy {
        start_noise_m: cfg.train.start_noise_m,
        seed: cfg.train.seed,
        restart_from_truth: false,
    };
    let deploy = predict(&out.net, &out.meta, &test_ds, starts, &device);
    let e = Errors::of(&deploy, &truth);
    writeln!(
        summary,
        "{} {} channels={} levels={} motion={}: deployable mean {:.2} m, median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} windows); trained in {:.0} s",
        cfg.name, cfg.model.kind, cfg.features.channels, cfg.features.levels, cfg.features.motion, e.mean, e.median, e.p75, e.p90, e.n, out.seconds
    )?;
    let params = match &out.net {
        crate::model::Trained::Fc(n) | crate::model::Trained::Landmarks(n) => n.num_params(),
        crate::model::Trained::Gru(n) => n.num_params(),
    };
    writeln!(
        summary,
        "  {params} parameters: {:.1} KiB as int8 weights (budget 128 KiB)",
        params as f64 / 1024.0
    )?;
    if cfg.model.kind == crate::model::ModelKind::Gru {
        let restarted = Deploy {
            restart_from_truth: true,
            ..starts
        };
        let diag = predict(&out.net, &out.meta, &test_ds, restarted, &device);
        let d = Errors::of(&diag, &truth);
        writeln!(summary, "  diagnostic only (previous positions restarted from the truth): mean {:.2} m, median {:.2} m", d.mean, d.median)?;
    }
    // Beyond the paper: the same network fused with the path filter, its
    // map from the training recordings (deployable, the same start draws).
    let fused = match &out.net {
        crate::model::Trained::Gru(net) => {
            let map = crate::pathfilter::PathMap::build(&tr, cfg.features.attitude, cfg.filter)?;
            let f = crate::inference::predict_fused(
                &map,
                &te,
                net,
                &out.meta,
                &test_ds,
                cfg.train.start_noise_m,
                cfg.train.seed,
                &device,
            )?;
            let e = Errors::of(&f, &truth);
            writeln!(
                summary,
                "  fused with the path filter ({} nodes from the training recordings): deployable mean {:.2} m, median {:.2} m, p90 {:.2} m",
                map.len(),
                e.mean,
                e.median,
                e.p90
            )?;
            Some(crate::inference::Report::of(&cfg.name, &test_ds, &f))
        }
        _ => None,
    };
    let saved = crate::inference::SavedModel::of_training(
        &cfg,
        out.meta.clone(),
        build_spec.features.clone(),
        &tr,
    )?;
    crate::inference::Model::save(&saved, &out.net, output)?;
    let report = crate::inference::Report::of(&cfg.name, &test_ds, &deploy);
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "config": cfg.name, "kind": cfg.model.kind, "channels": cfg.features.channels, "levels": cfg.features.levels, "motion": cfg.features.motion,
        "train_seconds": out.seconds, "parameters": params, "validation": report,
        "validation_fused_with_path_filter": fused,
    }))?;
    crate::atomic::write_atomically(&output.join("report.json"), |w| {
        Ok(w.write_all(json.as_bytes())?)
    })?;
    eprintln!("model -> {}", output.display());
    Ok(())
}
