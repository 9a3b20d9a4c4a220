//! The deployment path: a saved actor, its fixed input normalisation, and deterministic,
//! allocation-free inference behind the planner's [`NullSpacePolicy`] seam. Needs no tensor library:
//! a flight-software user builds this crate with `default-features = false`.
//!
//! A model is a directory with `actor.safetensors` (tensors `l0.weight` `(hidden, obs)`, `l0.bias`,
//! `l1.weight`, `l1.bias`, `l2.weight` `(2 act, hidden)`, `l2.bias`: PyTorch's `Linear` layout; the first
//! `act` outputs are the Gaussian mean, the rest the log standard deviation) and `actor.json`
//! ([`ModelInfo`]: widths, the observation scale, `phi_max`, and where the model came from).
//!
//! An ensemble is a directory with `ensemble.json` ([`EnsembleInfo`]) naming member model directories;
//! its policy acts on the componentwise median of its members' deterministic actions
//! ([`ModelPolicy::from_members`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use spacebot_dyn::math::{JointVector, Real};
use spacebot_planner::kind::{Planar, RobotKind};
use spacebot_planner::{ActionKind, Interface, NullSpacePolicy, Observation, StateKind, StateWriter, scale_into};

use crate::error::{Error, Result};
use crate::io::{TensorFile, TensorWriter, write_atomic};
use crate::manifest::{MANIFEST_FILE, Manifest, ManifestKind, ManifestMember, relative_path};
use crate::mlp::{MAX_HIDDEN, MAX_IO, Mlp, MlpShape};

/// The `format` field of every `actor.json`.
pub const MODEL_FORMAT: &str = "spacebot-actor";

/// `actor.json`: what a model needs beside its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelInfo {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// File format version (1).
    pub version: u32,
    /// Observation width (14 for 3 joints with the paper's state).
    pub obs_dim: usize,
    /// Which state the network reads (`paper` when absent: files written before the field existed).
    #[serde(default)]
    pub state: StateKind,
    /// What its action means (`joint` when absent).
    #[serde(default)]
    pub action: ActionKind,
    /// Joints of the robot (when absent: `act_dim`, the joint-space action's width).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<usize>,
    /// Control periods each decision is held for (1 when absent).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub action_repeat: usize,
    /// Action width (joints).
    pub act_dim: usize,
    /// Hidden width.
    pub hidden: usize,
    /// Per-input multipliers applied before the network.
    pub observation_scale: Vec<f32>,
    /// The action bound: `phi_dot = phi_max tanh(mean)`, rad/s.
    pub phi_max: Real,
    /// Where the model came from (strategy, seed, epochs, revision, ...).
    #[serde(default)]
    pub provenance: BTreeMap<String, String>,
}

fn one() -> usize {
    1
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's `skip_serializing_if` passes a reference
fn is_one(n: &usize) -> bool {
    *n == 1
}

impl ModelInfo {
    /// The width of the actor's output ([`ActionKind::head_len`]).
    pub fn head_len(&self) -> usize {
        self.action.head_len(self.interface().joints)
    }

    /// What the model reads and writes.
    pub fn interface(&self) -> Interface {
        Interface {
            joints: self.joints.unwrap_or(self.act_dim),
            state: self.state,
            action: self.action,
            action_repeat: self.action_repeat,
        }
    }

    /// The robot file a spatial model was trained on ([`ROBOT_KEY`] in its provenance); `None` for
    /// the planar paper robot.
    pub fn robot(&self) -> Option<&str> {
        self.provenance.get(ROBOT_KEY).map(String::as_str)
    }

    /// The numbers of one point of the state's `p_i`: 3 for a model trained on a spatial robot
    /// ([`ModelInfo::robot`]), 2 in the plane.
    pub fn point_dim(&self) -> usize {
        if self.robot().is_some() { 3 } else { 2 }
    }
}

/// The robot file the model or ensemble in `dir` was trained on ([`ModelInfo::robot`]; an ensemble's
/// first member's): `None` for the planar paper robot. Chooses the kind to load it as
/// ([`ModelPolicy::load_for`], which checks every member).
///
/// # Errors
/// As [`ActorModel::load`] and [`EnsembleInfo::load`].
pub fn trained_robot(dir: &Path) -> Result<Option<String>> {
    let dir = crate::io::resolve_saved(dir)?;
    let model = if EnsembleInfo::is_ensemble(&dir) {
        let info = EnsembleInfo::load(&dir)?;
        let Some(first) = info.members.first() else { return Ok(None) };
        ActorModel::load(&dir.join(first))?
    } else {
        ActorModel::load(&dir)?
    };
    Ok(model.info().robot().map(str::to_owned))
}

/// The provenance key that names the robot file (URDF) a model was trained on; absent for the
/// planar paper robot.
pub const ROBOT_KEY: &str = "robot";

/// A trained actor.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorModel {
    info: ModelInfo,
    mlp: Mlp,
}

impl ActorModel {
    /// A model from a trained actor network (output `2 act_dim`: mean, log std).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] when the scale does not fit the network, [`Error::InvalidConfig`] for
    /// an odd output width or a non-positive `phi_max`.
    pub fn new(
        mlp: Mlp,
        interface: Interface,
        observation_scale: Vec<f32>,
        phi_max: Real,
        provenance: BTreeMap<String, String>,
    ) -> Result<Self> {
        let shape = mlp.shape();
        let info = ModelInfo {
            format: MODEL_FORMAT.into(),
            version: 1,
            obs_dim: shape.input,
            state: interface.state,
            action: interface.action,
            joints: (interface.action != ActionKind::Joint).then_some(interface.joints),
            action_repeat: interface.action_repeat,
            act_dim: interface.act_dim(),
            hidden: shape.hidden,
            observation_scale,
            phi_max,
            provenance,
        };
        Self::check(&info, &mlp)?;
        Ok(Self { info, mlp })
    }

    fn check(info: &ModelInfo, mlp: &Mlp) -> Result<()> {
        let shape = mlp.shape();
        if info.format != MODEL_FORMAT || info.version != 1 {
            return Err(Error::Checkpoint {
                message: format!(
                    "not a {MODEL_FORMAT} version 1 file (format {:?}, version {})",
                    info.format, info.version
                ),
            });
        }
        if shape.output != info.head_len()
            || shape.input != info.obs_dim
            || info.interface().obs_dim_in(info.point_dim()) != info.obs_dim
            || info.interface().act_dim() != info.act_dim
        {
            return Err(Error::InvalidConfig { message: format!("actor widths {shape:?} do not fit {info:?}") });
        }
        if info.action_repeat == 0 {
            return Err(Error::InvalidConfig { message: "action_repeat must be >= 1".into() });
        }
        if info.observation_scale.len() != info.obs_dim {
            return Err(Error::DimensionMismatch {
                what: "observation scale",
                expected: info.obs_dim,
                got: info.observation_scale.len(),
            });
        }
        if !(info.phi_max.is_finite() && info.phi_max > 0.0) || info.observation_scale.iter().any(|s| !s.is_finite()) {
            return Err(Error::InvalidConfig {
                message: "phi_max and the observation scale must be finite, phi_max > 0".into(),
            });
        }
        Ok(())
    }

    /// The description.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// The files of the model in `dir`.
    pub fn files(dir: &Path) -> (PathBuf, PathBuf) {
        (dir.join("actor.safetensors"), dir.join("actor.json"))
    }

    /// The files a model directory's manifest lists (the actor, and its run's `config.toml` and
    /// `train.csv` where present).
    pub const FILES: [&'static str; 4] = ["actor.safetensors", "actor.json", "config.toml", "train.csv"];

    /// Writes the model directory `dir` as one unit: `actor.safetensors`, `actor.json` and the manifest
    /// (see [`ActorModel::save_with`]).
    ///
    /// # Errors
    /// As [`ActorModel::save_with`].
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.save_with(dir, &[], None)
    }

    /// Writes the model directory `dir` as one unit ([`spacebot_dyn::files::write_dir`], like a
    /// training save): the actor's two files, `extras` (for example the run's `config.toml` and
    /// `train.csv`, or a distillation's record) and a manifest of the [`ActorModel::FILES`] among them
    /// (`config_version`: the version of that `config.toml`). A reader sees the old folder or the new
    /// one, never a mix. A `config.toml` or `train.csv` already in `dir` is kept (and listed). An
    /// existing `dir` may hold only these files (an older save of it, or nothing).
    ///
    /// # Errors
    /// [`Error::Io`], naming the folder; a `dir` holding other files is refused untouched.
    pub fn save_with(&self, dir: &Path, extras: &[(&str, &[u8])], config_version: Option<u32>) -> Result<()> {
        let [weights, info] = self.encode()?;
        // A run's `config.toml` and `train.csv` already beside an older save stay with the model.
        let kept: Vec<(&str, Vec<u8>)> = Self::FILES[2..]
            .iter()
            .filter(|name| !extras.iter().any(|(e, _)| e == *name))
            .filter_map(|name| std::fs::read(dir.join(name)).ok().map(|bytes| (*name, bytes)))
            .collect();
        let mut contents: Vec<(&str, &[u8])> = vec![(Self::FILES[0], &weights), (Self::FILES[1], &info)];
        contents.extend(extras.iter().copied().filter(|(name, _)| *name != Self::FILES[0] && *name != Self::FILES[1]));
        contents.extend(kept.iter().map(|(name, bytes)| (*name, bytes.as_slice())));
        let listed: Vec<(&str, &[u8])> =
            contents.iter().copied().filter(|(name, _)| Self::FILES.contains(name)).collect();
        let manifest = Manifest::of_contents(ManifestKind::Model, config_version, &listed).to_bytes()?;
        contents.push((MANIFEST_FILE, &manifest));
        spacebot_dyn::files::write_dir(dir, &contents).map_err(|source| Error::Io { path: dir.to_path_buf(), source })
    }

    /// The bytes of `actor.safetensors` and `actor.json`.
    ///
    /// # Errors
    /// [`Error::Checkpoint`] if the serialisers refuse the data.
    pub fn encode(&self) -> Result<[Vec<u8>; 2]> {
        let mut writer = TensorWriter::new();
        for (l, (i, o)) in self.mlp.shape().layers().into_iter().enumerate() {
            let (w, b) = self.mlp.layer(l);
            writer.add(format!("l{l}.weight"), &[o, i], w);
            writer.add(format!("l{l}.bias"), &[o], b);
        }
        writer.meta("format", MODEL_FORMAT);
        let text =
            serde_json::to_string_pretty(&self.info).map_err(|e| Error::Checkpoint { message: e.to_string() })?;
        Ok([writer.to_bytes()?, text.into_bytes()])
    }

    /// Reads a model directory (or the path of either of its two files), checking the two files against
    /// the directory's manifest where it has one.
    ///
    /// # Errors
    /// [`Error::Io`] for a missing file; [`Error::Checkpoint`] for a truncated, foreign or mismatched one,
    /// or one whose content differs from the manifest.
    pub fn load(path: &Path) -> Result<Self> {
        // A file's directory; a path that is not there names itself in the error.
        let path = &crate::io::resolve_saved(path)?;
        let dir = if path.is_file() {
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            if !Self::FILES[..2].contains(&name) {
                return Err(Error::Checkpoint {
                    message: format!(
                        "{} is not a model: name a model folder, or its actor.json or actor.safetensors",
                        path.display()
                    ),
                });
            }
            path.parent().unwrap_or(Path::new("."))
        } else {
            path
        };
        if let Some(manifest) = Manifest::load(dir)? {
            manifest.verify(dir, &Self::FILES[..2])?;
        }
        let (weights, json) = Self::files(dir);
        let text = crate::io::read(&json)?;
        let info: ModelInfo = serde_json::from_slice(&text)
            .map_err(|e| Error::Checkpoint { message: format!("{}: {e}", json.display()) })?;
        let too_wide = |what: &str, value: usize, max: usize| {
            (value == 0 || value > max).then(|| Error::Checkpoint {
                message: format!("{}: {what} = {value} must lie in 1..={max}", json.display()),
            })
        };
        let widths =
            [("hidden", info.hidden, MAX_HIDDEN), ("obs_dim", info.obs_dim, MAX_IO), ("act_dim", info.act_dim, MAX_IO)];
        if let Some(e) = widths.into_iter().find_map(|(w, v, m)| too_wide(w, v, m)) {
            return Err(e);
        }
        let file = TensorFile::open(&weights)?;
        let shape = MlpShape { input: info.obs_dim, hidden: info.hidden, output: info.head_len() };
        let mut params = Vec::with_capacity(shape.len());
        for (l, (i, o)) in shape.layers().into_iter().enumerate() {
            params.extend(file.get(&format!("l{l}.weight"), &[o, i])?);
            params.extend(file.get(&format!("l{l}.bias"), &[o])?);
        }
        let mlp = Mlp::from_params(shape, params)
            .map_err(|e| Error::Checkpoint { message: format!("{}: {e}", weights.display()) })?;
        Self::check(&info, &mlp)?;
        Ok(Self { info, mlp })
    }

    /// The deterministic action (`tanh(mean)` in `[-1, 1]`, or a discrete actor's decision of highest
    /// score) for a raw (unscaled) state, through the training-time forward pass ([`Mlp::forward_one`]);
    /// allocates (tests and tools; the policy does not).
    pub fn action(&self, state: &[f32]) -> Vec<f32> {
        let x: Vec<f32> = state.iter().zip(&self.info.observation_scale).map(|(v, s)| v * s).collect();
        let mut scratch = vec![0.0; 2 * self.info.hidden];
        let mut out = vec![0.0; self.info.head_len()];
        self.mlp.forward_one(&x, &mut scratch, &mut out);
        let mut action = vec![0.0; self.info.act_dim];
        self.info.action.deterministic(&out, &mut action);
        action
    }
}

/// The actor frozen for inference: weights transposed (`in x out`), so that every layer is a sum of
/// scaled weight rows, vectorised across the outputs without horizontal sums.
#[derive(Debug, Clone)]
struct FrozenMlp {
    shape: MlpShape,
    /// Per layer: `W^T` row-major `in x out`, and the bias.
    layers: [(Vec<f32>, Vec<f32>); 3],
}

impl FrozenMlp {
    fn new(mlp: &Mlp) -> Self {
        let shape = mlp.shape();
        let layer = |l: usize| {
            let (i, o) = shape.layers()[l];
            let (w, b) = mlp.layer(l);
            let mut wt = vec![0.0; i * o];
            for r in 0..o {
                for c in 0..i {
                    wt[c * o + r] = w[r * i + c];
                }
            }
            (wt, b.to_vec())
        };
        Self { shape, layers: [layer(0), layer(1), layer(2)] }
    }

    /// `out = f(x)`; `h1`, `h2` of the hidden width. Allocation-free.
    fn forward(&self, x: &[f32], h1: &mut [f32], h2: &mut [f32], out: &mut [f32]) {
        struct Op<'a>(&'a FrozenMlp, &'a [f32], &'a mut [f32], &'a mut [f32], &'a mut [f32]);
        impl pulp::WithSimd for Op<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: pulp::Simd>(self, _: S) {
                let Op(net, x, h1, h2, out) = self;
                rows_sum(&net.layers[0].0, &net.layers[0].1, x, h1, true);
                rows_sum(&net.layers[1].0, &net.layers[1].1, h1, h2, true);
                rows_sum(&net.layers[2].0, &net.layers[2].1, h2, out, false);
            }
        }
        debug_assert_eq!(x.len(), self.shape.input);
        pulp::Arch::new().dispatch(Op(self, x, h1, h2, out));
    }
}

/// `y = b + sum_i x_i W^T_i` (optionally ReLU), `W^T` row-major `x.len() x y.len()`.
#[inline(always)]
fn rows_sum(wt: &[f32], b: &[f32], x: &[f32], y: &mut [f32], relu: bool) {
    let o = y.len();
    y.copy_from_slice(b);
    for (xi, row) in x.iter().zip(wt.chunks_exact(o)) {
        if *xi != 0.0 {
            for (yk, wk) in y.iter_mut().zip(row) {
                *yk += xi * wk;
            }
        }
    }
    if relu {
        for v in y.iter_mut() {
            *v = v.max(0.0);
        }
    }
}

/// A trained actor, or the median of several, as a [`NullSpacePolicy`]:
/// `phi_dot = phi_max tanh(mean(scale * s))`, deterministic, allocation-free after construction. A
/// model trained with an action repeat `k` decides at every `k`-th control period from
/// [`NullSpacePolicy::reset`] on and holds its action in between, as in training. An ensemble
/// ([`ModelPolicy::from_members`]) computes the state once, runs every member's network on it and takes,
/// per action component, the median of the members' `tanh(mean)` (the mean of the middle two for an
/// even count); for the one-number `null-speed` action that is the median signed speed along the curve.
///
/// One type for every kind of robot (the plane by default): the state writer is the kind's, and a
/// model drives only a robot with its joint count ([`ModelInfo::robot`] names the robot it was
/// trained on).
#[derive(Debug, Clone)]
pub struct ModelPolicy<K: RobotKind = Planar> {
    name: String,
    /// The first member's description (every member shares its interface, scale and `phi_max`).
    info: ModelInfo,
    ensemble: Option<EnsembleInfo>,
    nets: Vec<FrozenMlp>,
    writer: StateWriter<K>,
    action: Vec<Real>,
    state: Vec<Real>,
    x: Vec<f32>,
    h1: Vec<f32>,
    h2: Vec<f32>,
    out: Vec<f32>,
    /// One member's deterministic action.
    member: Vec<f32>,
    /// Per action component, every member's deterministic action (component-major).
    votes: Vec<f32>,
    /// The combined action in `[-1, 1]`.
    decided: Vec<f32>,
    /// Control periods since the last decision.
    held: usize,
}

impl ModelPolicy<Planar> {
    /// The policy of `model`, reported as `name`.
    pub fn new(model: &ActorModel, name: impl Into<String>) -> Self {
        Self::new_for(model, name)
    }

    /// The median ensemble of `members`, reported as `name`.
    ///
    /// # Errors
    /// As [`ModelPolicy::from_members_for`].
    pub fn from_members(members: &[ActorModel], name: impl Into<String>) -> Result<Self> {
        Self::from_members_for(members, name)
    }

    /// Loads `dir` for the plane ([`ModelPolicy::load_for`]).
    ///
    /// # Errors
    /// As [`ModelPolicy::load_for`].
    pub fn load(dir: &Path) -> Result<Self> {
        Self::load_for(dir)
    }
}

impl<K: RobotKind> ModelPolicy<K> {
    /// The policy of `model` for a robot of this kind, reported as `name`.
    pub fn new_for(model: &ActorModel, name: impl Into<String>) -> Self {
        Self::build(std::slice::from_ref(model), name.into())
    }

    /// The median ensemble of `members` for a robot of this kind, reported as `name`.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for no member, or a member whose interface (joints, state, action,
    /// action repeat), `phi_max`, observation scale or robot differs from the first member's.
    pub fn from_members_for(members: &[ActorModel], name: impl Into<String>) -> Result<Self> {
        Self::check_members(members)?;
        Ok(Self::build(members, name.into()))
    }

    /// That `members` is not empty and every member agrees with the first (see [`Self::from_members`]).
    fn check_members(members: &[ActorModel]) -> Result<()> {
        let Some(first) = members.first() else {
            return Err(Error::InvalidConfig { message: "an ensemble needs at least one member".into() });
        };
        let reference = first.info();
        if members.len() > 1 && reference.action == ActionKind::RelaxedDiscrete {
            // The median of decision indices is not a decision anyone voted for.
            return Err(Error::InvalidConfig {
                message: "a median ensemble of `relaxed-discrete` agents is not defined: their decisions are \
                          indices, not speeds"
                    .into(),
            });
        }
        for (k, m) in members.iter().enumerate().skip(1) {
            let info = m.info();
            let differs = if info.interface() != reference.interface() {
                Some(format!("interface {:?} (member 0: {:?})", info.interface(), reference.interface()))
            } else if info.phi_max != reference.phi_max {
                Some(format!("phi_max {} (member 0: {})", info.phi_max, reference.phi_max))
            } else if info.observation_scale != reference.observation_scale {
                Some("observation scale".into())
            } else if info.robot() != reference.robot() {
                Some(format!("robot {:?} (member 0: {:?})", info.robot(), reference.robot()))
            } else {
                None
            };
            if let Some(what) = differs {
                return Err(Error::InvalidConfig { message: format!("ensemble member {k} differs in its {what}") });
            }
        }
        Ok(())
    }

    /// Members already checked to agree.
    fn build(members: &[ActorModel], name: String) -> Self {
        let info = members[0].info().clone();
        let h = members.iter().map(|m| m.info().hidden).max().unwrap_or(0);
        Self {
            name,
            ensemble: None,
            nets: members.iter().map(|m| FrozenMlp::new(m.mlp())).collect(),
            writer: info.interface().writer(),
            action: vec![0.0; info.act_dim],
            state: vec![0.0; info.obs_dim],
            x: vec![0.0; info.obs_dim],
            h1: vec![0.0; h],
            h2: vec![0.0; h],
            out: vec![0.0; info.head_len()],
            member: vec![0.0; info.act_dim],
            votes: vec![0.0; members.len() * info.act_dim],
            decided: vec![0.0; info.act_dim],
            held: 0,
            info,
        }
    }

    /// The combined action for `self.state` into `decided`: scaled into `x`, each member forward into
    /// `out`, its deterministic action into `votes`, the median per component. Allocation-free.
    fn infer(&mut self) {
        scale_into(&self.state, &self.info.observation_scale, &mut self.x);
        let count = self.nets.len();
        for (m, net) in self.nets.iter().enumerate() {
            let h = net.shape.hidden;
            net.forward(&self.x, &mut self.h1[..h], &mut self.h2[..h], &mut self.out);
            self.info.action.deterministic(&self.out, &mut self.member);
            for (j, a) in self.member.iter().enumerate() {
                self.votes[j * count + m] = *a;
            }
        }
        for (d, votes) in self.decided.iter_mut().zip(self.votes.chunks_exact_mut(count)) {
            *d = median(votes);
        }
    }

    /// The description of the (first) member: the interface every member shares.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// How many actors vote (1 for a single model).
    pub fn members(&self) -> usize {
        self.nets.len()
    }

    /// The `ensemble.json` the policy was loaded from, if it was.
    pub fn ensemble_info(&self) -> Option<&EnsembleInfo> {
        self.ensemble.as_ref()
    }

    /// Loads `dir` (a model, or an ensemble when it holds `ensemble.json`) for a robot of this kind and
    /// names the policy `model:<dir>`.
    ///
    /// # Errors
    /// As [`ActorModel::load`] and [`EnsembleInfo::load`]; [`ModelPolicy::from_members`]'s for members
    /// that do not agree; [`Error::InvalidConfig`] for a model trained on a robot of another kind.
    pub fn load_for(dir: &Path) -> Result<Self> {
        let name = format!("model:{}", dir.display());
        if !EnsembleInfo::is_ensemble(dir) {
            let model = ActorModel::load(dir)?;
            Self::check_kind(&model, dir)?;
            return Ok(Self::new_for(&model, name));
        }
        let ensemble = EnsembleInfo::load(dir)?;
        let members = ensemble.load_members(dir)?;
        if let Some(first) = members.first() {
            Self::check_kind(first, dir)?;
        }
        let mut policy = Self::from_members_for(&members, name)?;
        policy.ensemble = Some(ensemble);
        Ok(policy)
    }

    /// That `model` was trained on a robot of this kind (the plane: no robot file named).
    fn check_kind(model: &ActorModel, dir: &Path) -> Result<()> {
        if model.info().point_dim() != <K::Point as spacebot_planner::kind::Point>::DIM {
            let trained =
                model.info().robot().map_or_else(|| "the planar paper robot".to_string(), |r| format!("`{r}`"));
            return Err(Error::InvalidConfig {
                message: format!("{} was trained on {trained}; it cannot drive a {} robot", dir.display(), K::NAME),
            });
        }
        Ok(())
    }

    /// The deterministic action in `[-1, 1]` for a raw state of Eq. (13). Allocation-free.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for wrong lengths, [`Error::NonFinite`] for a NaN or an infinity
    /// in the state (a network would map it to a finite, meaningless action).
    pub fn action(&mut self, state: &[Real], action: &mut [f32]) -> Result<()> {
        if state.len() != self.info.obs_dim {
            return Err(Error::DimensionMismatch { what: "state", expected: self.info.obs_dim, got: state.len() });
        }
        if let Some(index) = state.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { what: "state", index });
        }
        if action.len() != self.info.act_dim {
            return Err(Error::DimensionMismatch { what: "action", expected: self.info.act_dim, got: action.len() });
        }
        self.state.copy_from_slice(state);
        self.infer();
        action.copy_from_slice(&self.decided);
        Ok(())
    }
}

/// The median of `v` (the mean of the middle two for an even length), sorting `v` in place; NaN sorts
/// last. Allocation-free; `v` must not be empty.
fn median(v: &mut [f32]) -> f32 {
    v.sort_unstable_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

impl<K: RobotKind> NullSpacePolicy<K> for ModelPolicy<K> {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, observation: &Observation<'_, K>, phi_dot: &mut JointVector) -> spacebot_planner::Result<()> {
        self.decide(observation, phi_dot.len())?;
        let phi_max = self.info.phi_max.min(observation.phi_max);
        self.info.action.phi_dot_in::<K>(observation.jacobian, &self.action, phi_max, phi_dot)
    }

    /// As [`NullSpacePolicy::act`], with the shift rate of a relaxed action
    /// ([`spacebot_planner::ActionKind::v_dev`]; zero for the others).
    fn act_relaxed(
        &mut self,
        observation: &Observation<'_, K>,
        phi_dot: &mut JointVector,
        v_dev: &mut K::Point,
    ) -> spacebot_planner::Result<()> {
        self.act(observation, phi_dot)?;
        *v_dev = self.info.action.v_dev_in::<K>(&self.action, observation.shift, observation.step.dt)?;
        Ok(())
    }

    fn reset(&mut self) {
        self.held = 0;
    }

    fn decision_period(&self) -> usize {
        self.info.action_repeat
    }
}

impl<K: RobotKind> ModelPolicy<K> {
    /// Takes a new decision into `self.action` when one is due (every `action_repeat` periods).
    fn decide(&mut self, observation: &Observation<'_, K>, asked: usize) -> spacebot_planner::Result<()> {
        let policy_error = |message: String| spacebot_planner::Error::Policy { policy: self.name.clone(), message };
        let joints = self.info.interface().joints;
        if K::joints(observation.robot) != joints || asked != joints {
            return Err(policy_error(format!(
                "the model drives {} joints; the robot has {} and asks for {}",
                joints,
                K::joints(observation.robot),
                asked
            )));
        }
        if self.held == 0 {
            self.writer.write(observation, &mut self.state)?;
            if let Some(index) = self.state.iter().position(|v| !v.is_finite()) {
                return Err(policy_error(format!("state[{index}] = {} is not finite", self.state[index])));
            }
            self.infer();
            for (a, d) in self.action.iter_mut().zip(&self.decided) {
                *a = Real::from(*d);
            }
        }
        self.held = (self.held + 1) % self.info.action_repeat;
        Ok(())
    }
}

/// The provenance key that says a model was trained inside the environment's safety filter
/// ([`crate::EnvConfig::filter`]), and its one value: a deployment runs it inside the same filter
/// ([`crate::env_filter`]).
pub const FILTER_KEY: &str = "filter";

/// The value of [`FILTER_KEY`] for the CBF filter.
pub const FILTER_CBF: &str = "cbf";

/// The `format` field of every `ensemble.json`.
pub const ENSEMBLE_FORMAT: &str = "spacebot-ensemble";

/// The file that makes a directory an ensemble.
pub const ENSEMBLE_FILE: &str = "ensemble.json";

/// `ensemble.json`: the member model directories of a median ensemble ([`ModelPolicy::from_members`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnsembleInfo {
    /// Always [`ENSEMBLE_FORMAT`].
    pub format: String,
    /// File format version (1).
    pub version: u32,
    /// The member model directories, relative to the ensemble's directory (an absolute path stays as
    /// it is).
    pub members: Vec<PathBuf>,
    /// Where the ensemble came from (how the members were chosen, revision, ...).
    #[serde(default)]
    pub provenance: BTreeMap<String, String>,
}

impl EnsembleInfo {
    /// An ensemble of `members` (directories relative to where it is saved).
    pub fn new(members: Vec<PathBuf>, provenance: BTreeMap<String, String>) -> Self {
        Self { format: ENSEMBLE_FORMAT.into(), version: 1, members, provenance }
    }

    /// Whether `dir` holds an `ensemble.json`.
    pub fn is_ensemble(dir: &Path) -> bool {
        dir.join(ENSEMBLE_FILE).is_file()
    }

    /// Reads `dir/ensemble.json`.
    ///
    /// # Errors
    /// [`Error::Io`] for a missing file; [`Error::Checkpoint`] for a malformed or foreign one, or one
    /// that names no member.
    pub fn load(dir: &Path) -> Result<Self> {
        if let Some(manifest) = Manifest::load(dir)? {
            manifest.verify(dir, &[ENSEMBLE_FILE])?;
        }
        let path = dir.join(ENSEMBLE_FILE);
        let text = crate::io::read(&path)?;
        let bad = |message: String| Error::Checkpoint { message: format!("{}: {message}", path.display()) };
        let info: Self = serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))?;
        if info.format != ENSEMBLE_FORMAT || info.version != 1 {
            return Err(bad(format!(
                "not a {ENSEMBLE_FORMAT} version 1 file (format {:?}, version {})",
                info.format, info.version
            )));
        }
        if info.members.is_empty() {
            return Err(bad("names no member".into()));
        }
        Ok(info)
    }

    /// Writes `dir/ensemble.json` atomically.
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn save(&self, dir: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Checkpoint { message: e.to_string() })?;
        write_atomic(&dir.join(ENSEMBLE_FILE), text.as_bytes())
    }

    /// Loads every member, resolved against `dir`.
    ///
    /// # Errors
    /// As [`ActorModel::load`], the message naming the member.
    pub fn load_members(&self, dir: &Path) -> Result<Vec<ActorModel>> {
        let manifest = Manifest::load(dir)?;
        self.members
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let path = dir.join(m);
                if let Some(listed) = manifest.as_ref().and_then(|mf| mf.members.get(k)) {
                    let actual = Manifest::hash_of(&path)?;
                    if listed.path != *m || listed.manifest != actual {
                        return Err(Error::Checkpoint {
                            message: format!(
                                "ensemble member {}: its manifest is {actual}, the ensemble's manifest names {} with {}:                                  the member changed after the ensemble was assembled",
                                path.display(),
                                listed.path.display(),
                                listed.manifest
                            ),
                        });
                    }
                }
                ActorModel::load(&path).map_err(|e| match e {
                    Error::Checkpoint { message } => {
                        Error::Checkpoint { message: format!("ensemble member {}: {message}", path.display()) }
                    }
                    other => other,
                })
            })
            .collect()
    }

    /// Builds the ensemble directory `dir` from the model directories `sources` without copying them:
    /// `ensemble.json` names each source by its path relative to `dir`, and the ensemble's manifest
    /// records the hash of each source's manifest (a source without one gets one first). A source that
    /// is a training run's folder is pinned instead: its current save's model is copied into
    /// `dir/members/K-NAME` (the run replaces that save as it trains on), and the provenance says so.
    /// Checks that the result loads.
    ///
    /// # Errors
    /// [`Error::Io`]; as [`ActorModel::load`] for a source that is not a model; as
    /// [`ModelPolicy::from_members`] for sources that do not agree.
    pub fn assemble(dir: &Path, sources: &[&Path], mut provenance: BTreeMap<String, String>) -> Result<Self> {
        // A training run's folder: its current save, which the run replaces at its next save. Such a
        // member is pinned: its model is copied into `dir/members/` (as one unit, with the run's
        // `config.toml` and `train.csv`), so that the ensemble keeps loading as the run trains on.
        let resolved = sources.iter().map(|s| crate::io::resolve_saved(s)).collect::<Result<Vec<_>>>()?;
        let models = resolved.iter().map(|s| ActorModel::load(s)).collect::<Result<Vec<_>>>()?;
        ModelPolicy::<Planar>::check_members(&models)?;
        std::fs::create_dir_all(dir).map_err(|source| Error::Io { path: dir.to_path_buf(), source })?;
        let mut pinned_paths = Vec::with_capacity(sources.len());
        for (k, ((original, save), model)) in sources.iter().zip(&resolved).zip(&models).enumerate() {
            if *original == save.as_path() {
                pinned_paths.push(save.clone());
                continue;
            }
            let name: String = original
                .file_name()
                .map(|n| {
                    n.to_string_lossy()
                        .chars()
                        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
                        .collect()
                })
                .unwrap_or_default();
            let pinned = dir.join("members").join(format!("{k}-{name}"));
            let read = |file: &'static str| std::fs::read(save.join(file)).ok().map(|bytes| (file, bytes));
            let extras: Vec<(&str, Vec<u8>)> =
                [ActorModel::FILES[2], ActorModel::FILES[3]].into_iter().filter_map(read).collect();
            let extras: Vec<(&str, &[u8])> = extras.iter().map(|(f, b)| (*f, b.as_slice())).collect();
            let version = Manifest::load(save)?.and_then(|m| m.config_version);
            model.save_with(&pinned, &extras, version)?;
            provenance.insert(
                format!("pinned member {k}"),
                format!(
                    "{} copied from {} (the current save of a training run)",
                    relative_path(dir, &pinned)?.display(),
                    save.display()
                ),
            );
            pinned_paths.push(pinned);
        }
        let sources: Vec<&Path> = pinned_paths.iter().map(PathBuf::as_path).collect();
        let mut members = Vec::with_capacity(sources.len());
        let mut listed = Vec::with_capacity(sources.len());
        for source in sources {
            if !Manifest::exists(source) {
                Manifest::of_files(source, ManifestKind::Model, None, &ActorModel::FILES)?.save(source)?;
            }
            let path = relative_path(dir, source)?;
            listed.push(ManifestMember { path: path.clone(), manifest: Manifest::hash_of(source)? });
            members.push(path);
        }
        let info = Self::new(members, provenance);
        info.save(dir)?;
        let mut manifest = Manifest::of_files(dir, ManifestKind::Ensemble, None, &[ENSEMBLE_FILE])?;
        manifest.members = listed;
        manifest.save(dir)?;
        ModelPolicy::load(dir)?;
        Ok(info)
    }
}
