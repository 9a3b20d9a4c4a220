//! The checkpoint of a training run: `checkpoint.safetensors` (networks, optimiser moments, replay and
//! guide buffers, the best actor) and `checkpoint.json` (configuration, progress, rows, counters), tied
//! by a token, in the save folder that [`Trainer::save`] writes whole; [`Trainer::resume_for`] continues
//! bit for bit.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{EpochRow, Progress, TrainKind, Trainer};
use crate::config::TrainConfig;
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::io::{TensorFile, TensorWriter};
use crate::learner::SacState;
use crate::mlp::{Adam, Mlp, MlpShape};
use crate::replay::{GuideBuffer, ReplayBuffer};
use crate::rng::TrainRng;

/// The JSON half of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckpointJson {
    format: String,
    version: u32,
    /// Matches the safetensors header's `token`: the two files belong together.
    token: String,
    config: TrainConfig,
    progress: Progress,
    rows: Vec<EpochRow>,
    obs_dim: usize,
    act_dim: usize,
    /// The fixed input normalisation the learner saw (checked on resume).
    #[serde(default)]
    observation_scale: Vec<f32>,
    log_alpha: f32,
    adam_steps: [u64; 4],
    rng: TrainRng,
    updates: u64,
    buffer_len: usize,
    buffer_cursor: usize,
    /// The [`GuideBuffer`]'s length and cursor (0 without guidance).
    #[serde(default)]
    guide_len: usize,
    #[serde(default)]
    guide_cursor: usize,
}

/// The checkpoint files of a training run.
pub struct Checkpoint;

impl Checkpoint {
    /// `format` of `checkpoint.json`.
    pub const FORMAT: &'static str = "spacebot-checkpoint";

    /// The version written and read (2: configuration version 2, named epoch sums).
    pub const VERSION: u32 = 2;

    /// The robot file of the run saved in `dir` (its configuration's [`TrainConfig::robot`]: `None`
    /// for a planar run), to choose the kind to resume it as ([`Trainer::resume_for`]). The whole
    /// checkpoint is checked when it is resumed.
    ///
    /// # Errors
    /// [`Error::Io`] for a missing file, [`Error::Checkpoint`] for one that is not a checkpoint.
    pub fn robot(dir: &Path) -> Result<Option<String>> {
        let dir = &crate::io::resolve_saved(dir)?;
        let json = Self::files(dir).1;
        let bad =
            |e: String| Error::Checkpoint { message: format!("{} is not a spacebot checkpoint: {e}", json.display()) };
        let value: serde_json::Value =
            serde_json::from_slice(&crate::io::read(&json)?).map_err(|e| bad(e.to_string()))?;
        let config = value.get("config").ok_or_else(|| bad("no `config`".into()))?;
        match config.get("robot") {
            None | Some(serde_json::Value::Null) => Ok(None),
            Some(serde_json::Value::String(path)) => Ok(Some(path.clone())),
            Some(other) => Err(bad(format!("`config.robot` is {other}, not a file name"))),
        }
    }

    /// The two files in `dir`.
    pub fn files(dir: &Path) -> (PathBuf, PathBuf) {
        (dir.join("checkpoint.safetensors"), dir.join("checkpoint.json"))
    }

    /// The bytes of `checkpoint.safetensors` and `checkpoint.json`.
    pub(super) fn encode<K: TrainKind>(trainer: &Trainer<K>, state: &SacState) -> Result<[Vec<u8>; 2]> {
        let p = &trainer.progress;
        let token = format!("{}-{}-{}-{}", p.epochs_done, p.episode_in_epoch, p.env_steps, state.updates);
        let mut w = TensorWriter::new();
        for (name, net) in state.networks() {
            w.add(name, &[net.params().len()], net.params());
        }
        if let Some(best) = &trainer.best_actor {
            w.add("best_actor", &[best.params().len()], best.params());
        }
        for (k, adam) in state.adam.iter().enumerate() {
            w.add(format!("adam{k}.m"), &[adam.m.len()], &adam.m);
            w.add(format!("adam{k}.v"), &[adam.v.len()], &adam.v);
        }
        let (od, ad) = trainer.buffer.dims();
        let cap = trainer.buffer.capacity();
        let shapes = [[cap, od], [cap, ad], [cap, 1], [cap, od], [cap, 1]];
        for ((name, column), shape) in
            ["buffer.obs", "buffer.act", "buffer.reward", "buffer.next_obs", "buffer.terminated"]
                .into_iter()
                .zip(trainer.buffer.columns())
                .zip(shapes)
        {
            w.add(name, &shape, column);
        }
        let slots = trainer.guide_buffer.capacity();
        if slots > 0 {
            let [obs, label] = trainer.guide_buffer.columns();
            w.add("guide.obs", &[slots, od], obs);
            w.add("guide.label", &[slots, ad], label);
        }
        w.meta("format", Self::FORMAT);
        w.meta("token", token.clone());
        let body = CheckpointJson {
            format: Self::FORMAT.into(),
            version: Self::VERSION,
            token,
            config: trainer.config.clone(),
            progress: trainer.progress.clone(),
            rows: trainer.rows.clone(),
            obs_dim: od,
            act_dim: ad,
            observation_scale: trainer.scale.clone(),
            log_alpha: state.log_alpha,
            adam_steps: [state.adam[0].t, state.adam[1].t, state.adam[2].t, state.adam[3].t],
            rng: state.rng.clone(),
            updates: state.updates,
            buffer_len: trainer.buffer.len(),
            buffer_cursor: trainer.buffer.cursor(),
            guide_len: trainer.guide_buffer.len(),
            guide_cursor: trainer.guide_buffer.cursor(),
        };
        let text = serde_json::to_string(&body).map_err(|e| Error::Checkpoint { message: e.to_string() })?;
        Ok([w.to_bytes()?, text.into_bytes()])
    }

    pub(super) fn read<K: TrainKind>(dir: &Path) -> Result<Trainer<K>> {
        let dir = &crate::io::resolve_saved(dir)?;
        let (tensors, json) = Self::files(dir);
        let bad = |message: String| Error::Checkpoint { message };
        if let Some(manifest) = crate::manifest::Manifest::load(dir)? {
            let names = [&tensors, &json].map(|p| p.file_name().and_then(|n| n.to_str()).unwrap_or_default());
            manifest.verify(dir, &names)?;
        }
        let text = crate::io::read(&json)?;
        let value: serde_json::Value = serde_json::from_slice(&text)
            .map_err(|e| bad(format!("{} is not a spacebot checkpoint: {e}", json.display())))?;
        let (format, version) =
            (value.get("format").and_then(|f| f.as_str()), value.get("version").and_then(|v| v.as_u64()));
        if format != Some(Self::FORMAT) {
            return Err(bad(format!("{}: not a {} file (format {format:?})", json.display(), Self::FORMAT)));
        }
        if version != Some(u64::from(Self::VERSION)) {
            return Err(bad(format!(
                "{}: checkpoint version {version:?}; this build resumes version {} (a version-1 checkpoint, written \
                 before issue 20, resumes with revision {})",
                json.display(),
                Self::VERSION,
                crate::config::REMOVED_AFTER
            )));
        }
        let body: CheckpointJson = serde_json::from_value(value)
            .map_err(|e| bad(format!("{} is not a spacebot checkpoint: {e}", json.display())))?;
        let file = TensorFile::open(&tensors)?;
        if file.meta("token")? != body.token {
            return Err(bad(format!(
                "{} and {} are from different moments of the run",
                tensors.display(),
                json.display()
            )));
        }
        let config = body.config;
        config.validate()?;
        let (od, ad, h) = (body.obs_dim, body.act_dim, config.sac.hidden);
        let (actor_shape, q_shape) = SacState::shapes(config.learner, od, (ad, config.action.decisions()), h);
        let net = |name: &str, shape: MlpShape| -> Result<Mlp> {
            Mlp::from_params(shape, file.get(name, &[shape.len()])?)
                .map_err(|e| bad(format!("{}: {name}: {e}", tensors.display())))
        };
        let lens = [actor_shape.len(), q_shape.len(), q_shape.len(), 1];
        let mut adam = Vec::with_capacity(4);
        for (k, len) in lens.into_iter().enumerate() {
            adam.push(Adam {
                t: body.adam_steps[k],
                m: file.get(&format!("adam{k}.m"), &[len])?,
                v: file.get(&format!("adam{k}.v"), &[len])?,
            });
        }
        let adam: [Adam; 4] = adam.try_into().map_err(|_| bad("optimiser count".into()))?;
        let state = SacState {
            actor: net("actor", actor_shape)?,
            critics: [net("critic1", q_shape)?, net("critic2", q_shape)?],
            targets: [net("target1", q_shape)?, net("target2", q_shape)?],
            log_alpha: body.log_alpha,
            adam,
            rng: body.rng,
            updates: body.updates,
        };
        if let Some(what) = state.first_non_finite() {
            return Err(bad(format!("{}: {what} is not finite", tensors.display())));
        }
        let cap = config.sac.buffer_size;
        let columns = [
            file.get("buffer.obs", &[cap, od])?,
            file.get("buffer.act", &[cap, ad])?,
            file.get("buffer.reward", &[cap, 1])?,
            file.get("buffer.next_obs", &[cap, od])?,
            file.get("buffer.terminated", &[cap, 1])?,
        ];
        let buffer = ReplayBuffer::from_columns(od, ad, cap, body.buffer_len, body.buffer_cursor, columns)?;
        let env = Trainer::<K>::environment(&config)?;
        if env.observation_len() != od || env.action_len() != ad {
            return Err(bad(format!(
                "{}: the networks take {od} observations and give {ad} actions, but the configuration (state {}, \
                 action {}, {} joints) makes {} and {}",
                json.display(),
                config.state.name(),
                config.action.name(),
                K::joints(env.simulator().robot()),
                env.observation_len(),
                env.action_len()
            )));
        }
        let learner = crate::backend::build(config.learner, od, ad, config.sac.clone(), state)?;
        let best_actor = match body.progress.best_free {
            Some(_) => Some(net("best_actor", actor_shape)?),
            None => None,
        };
        let slots = config.guide_slots();
        let guide_buffer = if slots > 0 {
            let columns = [file.get("guide.obs", &[slots, od])?, file.get("guide.label", &[slots, ad])?];
            GuideBuffer::from_columns((od, ad, slots), body.guide_len, body.guide_cursor, columns)?
        } else {
            GuideBuffer::new(od, ad, 0)
        };
        let mut trainer = Trainer::assemble(config, env, learner, buffer, body.progress, body.rows)?;
        trainer.best_actor = best_actor;
        trainer.guide_buffer = guide_buffer;
        if !body.observation_scale.is_empty() && body.observation_scale != trainer.scale {
            return Err(bad(format!(
                "{}: the checkpoint was trained with another input normalisation",
                json.display()
            )));
        }
        Ok(trainer)
    }
}
