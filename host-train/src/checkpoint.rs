//! Checkpoints of a training run (written after every epoch, read by
//! `--resume`): the weights, the optimizer's state and where the run was.

use anyhow::{Context, Result};
use burn::module::Module;
use burn::optim::AdamConfig;
use serde::{Deserialize, Serialize};

use crate::sim::rng::Rng;

/// What a checkpoint holds besides the weights and the optimizer.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    /// Epochs completed.
    pub(crate) epoch: usize,
    /// The shuffling/noise generator.
    pub(crate) rng: u64,
    /// FC: the window order (shuffled in place every epoch).
    pub(crate) order: Vec<usize>,
    /// GRU: the sequence ends (shuffled in place every epoch).
    pub(crate) ends: Vec<(usize, usize)>,
    /// GRU: the last epoch's predictions.
    pub(crate) cache: Vec<[f32; 2]>,
    /// Carried GRU: both layers' states after every training window, the
    /// last epoch's (`2 * hidden` a window).
    #[serde(default)]
    pub(crate) states: Vec<f32>,
    /// What the run trains: the network, its inputs, the training
    /// parameters but the epochs, and the number of training windows
    /// ([`run_of`]); a resume from another run is refused by the first
    /// field that differs (absent in checkpoints from before it: refused).
    #[serde(default)]
    pub(crate) run: Option<serde_json::Value>,
}

/// The run a checkpoint belongs to: `parts`, named, as one JSON object.
pub(crate) fn run_of(parts: &[(&str, serde_json::Value)]) -> serde_json::Value {
    serde_json::Value::Object(
        parts
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect(),
    )
}

/// The first key path at which `a` and `b` differ (`model.hidden`, say).
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    match (a, b) {
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let path = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, &path),
                    _ => Some(path),
                }
            })
        }
        _ => (a != b).then(|| at.to_string()),
    }
}

impl CheckpointState {
    /// An FC or landmark run's state after `epoch` epochs.
    pub(crate) fn fc(epoch: usize, rng: u64, order: &[usize]) -> Self {
        CheckpointState {
            epoch,
            rng,
            order: order.to_vec(),
            ends: Vec::new(),
            cache: Vec::new(),
            states: Vec::new(),
            run: None,
        }
    }

    /// A GRU run's state after `epoch` epochs.
    pub(crate) fn gru(epoch: usize, rng: u64, ends: &[(usize, usize)], cache: &[[f32; 2]]) -> Self {
        CheckpointState {
            epoch,
            rng,
            order: Vec::new(),
            ends: ends.to_vec(),
            cache: cache.to_vec(),
            states: Vec::new(),
            run: None,
        }
    }

    /// A carried GRU run's state after `epoch` epochs.
    pub(crate) fn carried(epoch: usize, rng: u64, cache: &[[f32; 2]], states: &[f32]) -> Self {
        CheckpointState {
            states: states.to_vec(),
            ..Self::gru(epoch, rng, &[], cache)
        }
    }
}

/// A checkpoint directory: `model.bpk`, `optim.bin`, `state.json`, written
/// into `checkpoint.new` and swapped in whole, so an interruption leaves the
/// previous checkpoint intact.
pub(crate) struct Checkpoint {
    /// Where it was read from, for messages.
    pub(crate) dir: std::path::PathBuf,
    pub(crate) record: burn::store::ModuleRecord,
    pub(crate) optim: burn::tensor::Bytes,
    pub(crate) state: CheckpointState,
}

impl Checkpoint {
    pub(crate) fn save(
        dir: &std::path::Path,
        record: burn::store::ModuleRecord,
        opt: &burn::optim::ModuleOptimizer,
        state: &CheckpointState,
    ) -> Result<()> {
        let new = dir.with_extension("new");
        let old = dir.with_extension("old");
        let _ = std::fs::remove_dir_all(&new);
        std::fs::create_dir_all(&new).with_context(|| format!("creating {}", new.display()))?;
        record
            .save(new.join("model.bpk"))
            .map_err(|e| anyhow::anyhow!("writing checkpoint: {e:?}"))?;
        let bytes = opt
            .into_bytes()
            .map_err(|e| anyhow::anyhow!("checkpoint optimizer: {e:?}"))?;
        std::fs::write(new.join("optim.bin"), &bytes[..])
            .with_context(|| format!("writing {}", new.display()))?;
        std::fs::write(new.join("state.json"), serde_json::to_vec(state)?)
            .with_context(|| format!("writing {}", new.display()))?;
        let _ = std::fs::remove_dir_all(&old);
        if dir.exists() {
            std::fs::rename(dir, &old).with_context(|| format!("replacing {}", dir.display()))?;
        }
        std::fs::rename(&new, dir).with_context(|| format!("replacing {}", dir.display()))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    /// Puts the weights, the optimizer's state and the generator back, moves
    /// the progress bar to the epoch reached; returns the rest of the state.
    pub(crate) fn restore<M: Module>(
        self,
        net: &mut M,
        opt: &mut burn::optim::ModuleOptimizer,
        rng: &mut Rng,
        bar: &Option<indicatif::ProgressBar>,
    ) -> Result<CheckpointState> {
        *net = net.clone().load_record(self.record);
        *opt = std::mem::replace(opt, AdamConfig::new().init())
            .from_bytes(self.optim)
            .map_err(|e| {
                anyhow::anyhow!(
                    "{}: the optimizer's state does not read back ({e}): a damaged checkpoint; train again without --resume",
                    self.dir.join("optim.bin").display()
                )
            })?;
        *rng = Rng::from_state(self.state.rng);
        if let Some(b) = bar {
            b.set_position(self.state.epoch as u64);
        }
        Ok(self.state)
    }

    /// The checkpoint to resume from: `dir`, or its `.old` copy when an
    /// interruption fell between the two renames of [`Checkpoint::save`];
    /// None when not `resume`. The checkpoint must be of `run` ([`run_of`]),
    /// so that its weights fit the network they are loaded into.
    ///
    /// # Errors
    /// `resume` with no checkpoint, a checkpoint of another run, or files
    /// that do not read, each naming the path.
    pub(crate) fn resume(
        dir: Option<&std::path::Path>,
        resume: bool,
        run: &serde_json::Value,
    ) -> Result<Option<Self>> {
        let Some(dir) = dir.filter(|_| resume) else {
            return Ok(None);
        };
        let given = dir;
        let dir = if dir.join("state.json").exists() {
            dir.to_path_buf()
        } else {
            dir.with_extension("old")
        };
        if !dir.join("state.json").exists() {
            anyhow::bail!(
                "--resume: no checkpoint in {} (no state.json): nothing to resume; train without --resume",
                given.display()
            );
        }
        let sp = dir.join("state.json");
        let state: CheckpointState = serde_json::from_slice(
            &std::fs::read(&sp).with_context(|| format!("reading {}", sp.display()))?,
        )
        .with_context(|| format!("parsing {}", sp.display()))?;
        match &state.run {
            None => anyhow::bail!(
                "{}: a checkpoint from an older magloc, which does not say what it trains: train again without --resume",
                sp.display()
            ),
            Some(was) => {
                if let Some(field) = first_difference(was, run, "") {
                    anyhow::bail!(
                        "{}: a checkpoint of another training ({field} differs: {} there, {} here): train without --resume, or into another --output",
                        sp.display(),
                        lookup(was, &field),
                        lookup(run, &field)
                    );
                }
            }
        }
        let bp = dir.join("model.bpk");
        let record = burn::store::ModuleRecord::load(&bp)
            .map_err(|e| anyhow::anyhow!("reading {}: {e}", bp.display()))?;
        let op = dir.join("optim.bin");
        let optim = burn::tensor::Bytes::from_bytes_vec(
            std::fs::read(&op).with_context(|| format!("reading {}", op.display()))?,
        );
        Ok(Some(Checkpoint {
            dir,
            record,
            optim,
            state,
        }))
    }
}

/// The value at a dotted key path of `v`, as JSON ("absent" where none).
fn lookup(v: &serde_json::Value, path: &str) -> String {
    path.split('.')
        .try_fold(v, |v, k| v.get(k))
        .map_or("absent".to_string(), |x| x.to_string())
}
