//! `magloc train`: Train a model from a config (configs/*.toml) and evaluate it
//! on the config's validation recordings in the deployable mode.

use std::path::PathBuf;

use burn::module::Module as _;

/// The arguments of `magloc train` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The config.
    #[arg(long)]
    pub config: PathBuf,
    /// Output directory (model, metadata, report).
    #[arg(long)]
    pub output: PathBuf,
    /// Override the config's number of epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Override the config's channel set (1, 3, 9, 12; 0: levels only).
    #[arg(long)]
    pub channels: Option<usize>,
    /// Override: use level channels or not.
    #[arg(long)]
    pub levels: Option<bool>,
    /// Override the model kind (gru, fc, landmarks).
    #[arg(long)]
    pub kind: Option<magloc_train::model::ModelKind>,
    /// Override: feed the GRU the IMU's motion cues or not.
    #[arg(long)]
    pub motion: Option<bool>,
    /// Continue from OUTPUT/checkpoint (written after every epoch).
    #[arg(long)]
    pub resume: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        config,
        output,
        epochs,
        channels,
        levels,
        kind,
        motion,
        resume,
    } = args;
    run_train(
        &config, &output, epochs, channels, levels, kind, motion, resume,
    )
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn run_train(
    config: &std::path::Path,
    output: &std::path::Path,
    epochs: Option<usize>,
    channels: Option<usize>,
    levels: Option<bool>,
    kind: Option<magloc_train::model::ModelKind>,
    motion: Option<bool>,
    resume: bool,
) -> anyhow::Result<()> {
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::eval::Errors;
    use magloc_train::training::{load_split, predict, train};
    let mut cfg = magloc_train::config::Config::read(config)?;
    if let Some(e) = epochs {
        cfg.train.epochs = e;
    }
    if let Some(c) = channels {
        cfg.features.channels = c;
    }
    if let Some(l) = levels {
        cfg.features.levels = l;
    }
    if let Some(k) = kind {
        cfg.model.kind = k;
    }
    if let Some(m) = motion {
        cfg.features.motion = m;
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
    let landmarks = if cfg.model.kind == magloc_train::model::ModelKind::Landmarks {
        let l = magloc_train::landmarks::find(&tr, magloc_train::landmarks::Params::default());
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
    let out = train(
        &cfg.model,
        &cfg.train,
        &spec,
        cfg.features.levels,
        cfg.features.motion,
        &train_ds,
        &test_ds,
        true,
        Some(&output.join("checkpoint")),
        resume,
        &landmarks,
    )?;
    let device = burn::tensor::Device::default();
    let truth: Vec<[f32; 2]> = test_ds.windows.iter().map(|w| w.target).collect();
    let deploy = predict(
        &out.net,
        &out.meta,
        &test_ds,
        cfg.train.start_noise_m,
        cfg.train.seed,
        false,
        &device,
    );
    let e = Errors::of(&deploy, &truth);
    println!(
        "{} {} channels={} levels={} motion={}: deployable mean {:.2} m, median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} windows); trained in {:.0} s",
        cfg.name, cfg.model.kind, cfg.features.channels, cfg.features.levels, cfg.features.motion, e.mean, e.median, e.p75, e.p90, e.n, out.seconds
    );
    let params = match &out.net {
        magloc_train::training::Trained::Fc(n) | magloc_train::training::Trained::Landmarks(n) => {
            n.num_params()
        }
        magloc_train::training::Trained::Gru(n) => n.num_params(),
    };
    println!(
        "  {params} parameters: {:.1} KiB as int8 weights (budget 128 KiB)",
        params as f64 / 1024.0
    );
    if cfg.model.kind == magloc_train::model::ModelKind::Gru {
        let diag = predict(
            &out.net,
            &out.meta,
            &test_ds,
            cfg.train.start_noise_m,
            cfg.train.seed,
            true,
            &device,
        );
        let d = Errors::of(&diag, &truth);
        println!("  diagnostic only (previous positions restarted from the truth): mean {:.2} m, median {:.2} m", d.mean, d.median);
    }
    // Beyond the paper: the same network fused with the path filter, its
    // map from the training recordings (deployable, the same start draws).
    let fused = match &out.net {
        magloc_train::training::Trained::Gru(net) => {
            let map =
                magloc_train::pathfilter::PathMap::build(&tr, cfg.features.attitude, cfg.filter)?;
            let f = magloc_train::pathfilter::predict_fused(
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
            println!(
                "  fused with the path filter ({} nodes from the training recordings): deployable mean {:.2} m, median {:.2} m, p90 {:.2} m",
                map.len(),
                e.mean,
                e.median,
                e.p90
            );
            Some(magloc_train::inference::Report::of(&cfg.name, &test_ds, &f))
        }
        _ => None,
    };
    let saved = magloc_train::inference::SavedModel {
        name: cfg.name.clone(),
        meta: out.meta.clone(),
        features: build_spec.features.clone(),
        images: cfg.features.channels > 0,
        attitude: cfg.features.attitude,
        start_noise_m: cfg.train.start_noise_m,
        seed: cfg.train.seed,
        origin: tr.iter().find_map(|t| t.origin),
        rate: cfg.data.rate,
        world_frame: tr
            .iter()
            .all(|t| t.frame == magloc_shared::trace::Frame::World),
        config: Some(cfg.clone()),
    };
    magloc_train::inference::Model::save(&saved, &out.net, output)?;
    let report = magloc_train::inference::Report::of(&cfg.name, &test_ds, &deploy);
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "config": cfg.name, "kind": cfg.model.kind, "channels": cfg.features.channels, "levels": cfg.features.levels, "motion": cfg.features.motion,
        "train_seconds": out.seconds, "parameters": params, "validation": report,
        "validation_fused_with_path_filter": fused,
    }))?;
    magloc_train::atomic::write_atomically(&output.join("report.json"), |w| {
        Ok(w.write_all(json.as_bytes())?)
    })?;
    eprintln!("model -> {}", output.display());
    Ok(())
}
