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
            .map_err(|e| anyhow::anyhow!("checkpoint optimizer: {e:?}"))?;
        *rng = Rng::from_state(self.state.rng);
        if let Some(b) = bar {
            b.set_position(self.state.epoch as u64);
        }
        Ok(self.state)
    }

    /// The checkpoint to resume from: `dir`, or its `.old` copy when an
    /// interruption fell between the two renames of [`Checkpoint::save`].
    pub(crate) fn resume(dir: Option<&std::path::Path>, resume: bool) -> Result<Option<Self>> {
        let Some(dir) = dir.filter(|_| resume) else {
            return Ok(None);
        };
        let dir = if dir.join("state.json").exists() {
            dir.to_path_buf()
        } else {
            dir.with_extension("old")
        };
        if !dir.join("state.json").exists() {
            return Ok(None);
        }
        let state: CheckpointState =
            serde_json::from_slice(&std::fs::read(dir.join("state.json"))?)
                .with_context(|| format!("parsing {}", dir.join("state.json").display()))?;
        let record = burn::store::ModuleRecord::load(dir.join("model.bpk"))
            .map_err(|e| anyhow::anyhow!("reading {}: {e:?}", dir.display()))?;
        let optim = burn::tensor::Bytes::from_bytes_vec(
            std::fs::read(dir.join("optim.bin"))
                .with_context(|| format!("reading {}", dir.display()))?,
        );
        Ok(Some(Checkpoint {
            record,
            optim,
            state,
        }))
    }
}
