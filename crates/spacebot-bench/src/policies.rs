//! Every null-space policy by name, as `evaluate`, `simulate` and `benchmark` name them.

use std::path::Path;

use spacebot_planner::kind::Spatial;
use spacebot_planner::{NullSpacePolicy, ZeroPolicy};
use spacebot_rl::ModelPolicy;

use crate::baselines::{GpmSteepest, OraclePlanner, Potential, Sweep, SweepConfig};
use crate::cbf::{CbfConfig, Filter, Method};
use crate::error::{Error, Result};
use crate::gpm::{Gpm, GpmConfig, GradientMethod};
use crate::oracle::OracleConfig;
use crate::shield::{DEFAULT_FLOOR, Shield};

/// The names [`by_name`] knows, for messages and help.
pub const NAMES: &str = "none, gpm, gpm-fd, gpm-steepest, gpm-steepest-min, sweep, oracle-planner, clairvoyant, \
                         relaxed-clairvoyant, mpc, model:DIR, shield:NAME, cbf, cbf:NAME, priority";

/// Whether a policy of this name learns from the feasibility oracle or is the oracle: `oracle-planner`
/// plans with it; a model trained with guidance (`guide_fraction > 0`) or an ensemble with such a
/// member learned from it. `None` when the name is unknown or the model cannot be read.
pub fn uses_oracle(name: &str) -> Option<bool> {
    let name = strip_wrappers(name);
    match name {
        "oracle-planner" | "clairvoyant" | "relaxed-clairvoyant" => Some(true),
        "none" | "gpm" | "gpm-fd" | "gpm-steepest" | "gpm-steepest-min" | "sweep" | "cbf" | "priority" | "mpc" => {
            Some(false)
        }
        other => other.strip_prefix("model:").and_then(|dir| model_uses_oracle(Path::new(dir)).ok()),
    }
}

/// The gradient updates that trained the policy of this name (for an ensemble, summed over its
/// members: an ensemble of five costs five runs); `None` for a classical method or a model whose
/// provenance does not say (a distilled model counts its own updates only, not its teacher's).
pub fn training_updates(name: &str) -> Option<u64> {
    let name = strip_wrappers(name);
    model_updates(Path::new(name.strip_prefix("model:")?)).ok().flatten()
}

/// The policy inside a `shield:` or a `cbf:` (which learns nothing itself).
fn strip_wrappers(name: &str) -> &str {
    let name = name.strip_prefix("shield:").unwrap_or(name);
    name.strip_prefix("cbf:").unwrap_or(name)
}

fn model_updates(dir: &Path) -> Result<Option<u64>> {
    let dir = spacebot_rl::io::resolve_saved(dir)?;
    if spacebot_rl::EnsembleInfo::is_ensemble(&dir) {
        let info = spacebot_rl::EnsembleInfo::load(&dir)?;
        let mut total = 0;
        for member in &info.members {
            let Some(n) = model_updates(&dir.join(member))? else { return Ok(None) };
            total += n;
        }
        return Ok(Some(total));
    }
    let model = spacebot_rl::ActorModel::load(&dir)?;
    Ok(model.info().provenance.get("gradient_steps").and_then(|n| n.parse().ok()))
}

/// Whether the model in `dir` was trained with the oracle's guidance (for an ensemble: any member).
///
/// # Errors
/// A folder without a readable `config.toml` (or `ensemble.json`), such as a distilled model's.
pub fn model_uses_oracle(dir: &Path) -> Result<bool> {
    let dir = spacebot_rl::io::resolve_saved(dir)?;
    if spacebot_rl::EnsembleInfo::is_ensemble(&dir) {
        let info = spacebot_rl::EnsembleInfo::load(&dir)?;
        for member in &info.members {
            if model_uses_oracle(&dir.join(member))? {
                return Ok(true);
            }
        }
        return Ok(false);
    }
    Ok(spacebot_rl::TrainConfig::load(&dir.join("config.toml"))?.guide.fraction > 0.0)
}

/// The policies that run on a spatial robot so far (docs/architecture.md, "The robot seam").
pub const SPATIAL_POLICIES: &[&str] = &[
    "none",
    "gpm",
    "gpm-steepest",
    "gpm-steepest-min",
    "sweep",
    "clairvoyant (the moving yardstick: it knows the future)",
    "relaxed-clairvoyant (the same search with the shift's six axis directions in a tube)",
    "mpc (the search replanned every period, the obstacles extrapolated)",
    "model:DIR (a model trained on a spatial robot)",
    "shield:NAME (any of these inside the shield)",
    "cbf, cbf:NAME (the CBF safety filter, around nothing or NAME)",
    "priority (the three-level task priority)",
];

/// A fresh policy of this name for a spatial robot with `joints` joints: `none`, `gpm` (the analytic
/// gradient through the spatial point Jacobians), `gpm-steepest`, `gpm-steepest-min`, `sweep`,
/// `clairvoyant` (the beam search over the whole scenario, [`crate::clairvoyant`]),
/// `relaxed-clairvoyant` (the same over relaxed commands, the shift's six axis directions), `mpc` (the
/// search replanned every period, [`crate::mpc`], the same directions in its second search),
/// `model:DIR` (a model or ensemble trained on a spatial robot, [`ModelPolicy::load_for`]), any of
/// them as `shield:NAME`, the CBF filter `cbf` and `cbf:NAME` and the task priority `priority` (the
/// same code as the plane's, [`by_name`]).
///
/// # Errors
/// [`Error::InvalidConfig`] naming the spatial policies for any other name.
pub fn by_name_spatial(
    name: &str,
    joints: usize,
) -> Result<Box<dyn NullSpacePolicy<spacebot_planner::kind::Spatial> + Send>> {
    if let Some(policy) = of_any_kind::<Spatial>(name, joints, by_name_spatial)? {
        return Ok(policy);
    }
    Ok(match name {
        "gpm" => Box::new(crate::gpm::Gpm::<Spatial>::analytic(GpmConfig::default(), joints)),
        "gpm-steepest" => Box::new(GpmSteepest::<Spatial>::for_kind(Potential::Barrier, joints)),
        "gpm-steepest-min" => Box::new(GpmSteepest::<Spatial>::for_kind(Potential::MinClearance, joints)),
        "sweep" => Box::new(Sweep::<Spatial>::for_kind(SweepConfig::default(), joints)),
        other => {
            return Err(Error::InvalidConfig {
                message: format!(
                    "policy `{other}` does not run on a spatial robot yet; the spatial policies are {}",
                    SPATIAL_POLICIES.join(", ")
                ),
            });
        }
    })
}

/// A boxed policy of kind `K`, as [`by_name`] and [`by_name_spatial`] give them.
type Boxed<K> = Box<dyn NullSpacePolicy<K> + Send>;

/// The policies built the same way on every kind: `none`, `clairvoyant`, `relaxed-clairvoyant`, `mpc`
/// (the kind's shift directions), `cbf`, `priority`, and the wrappers `cbf:NAME`, `shield:NAME` and
/// `model:DIR`, whose inner policy `by_name` makes. `None` for any other name: the kind's own.
fn of_any_kind<K: spacebot_planner::kind::RobotKind>(
    name: &str,
    joints: usize,
    by_name: fn(&str, usize) -> Result<Boxed<K>>,
) -> Result<Option<Boxed<K>>> {
    let filter = |nominal: Option<Boxed<K>>, method| -> Result<Boxed<K>> {
        Ok(Box::new(Filter::<Boxed<K>, K>::for_kind(nominal, method, CbfConfig::default())?))
    };
    Ok(Some(match name {
        "none" => Box::new(ZeroPolicy),
        "clairvoyant" => {
            Box::new(crate::clairvoyant::Clairvoyant::with_settings(crate::clairvoyant::yardstick_settings()))
        }
        "relaxed-clairvoyant" => Box::new(crate::clairvoyant::Clairvoyant::relaxed_for::<K>()),
        "mpc" => Box::new(crate::mpc::Mpc::<K>::for_kind(crate::mpc::MpcConfig::default_for::<K>())?),
        "cbf" => filter(None, Method::Cbf)?,
        "priority" => filter(None, Method::Priority)?,
        other => {
            if let Some(inner) = other.strip_prefix("cbf:") {
                if inner.starts_with("cbf") || inner.starts_with("priority") {
                    return Err(Error::InvalidConfig { message: format!("`{other}`: a filter does not nest") });
                }
                filter(Some(by_name(inner, joints)?), Method::Cbf)?
            } else if let Some(inner) = other.strip_prefix("shield:") {
                if inner.starts_with("shield:") {
                    return Err(Error::InvalidConfig { message: format!("`{other}`: a policy is shielded once") });
                }
                Box::new(Shield::for_kind(by_name(inner, joints)?, DEFAULT_FLOOR)?)
            } else if let Some(dir) = other.strip_prefix("model:") {
                let model = ModelPolicy::<K>::load_for(Path::new(dir))
                    .map_err(|e| Error::InvalidConfig { message: format!("loading the model in {dir}: {e}") })?;
                deployed(model)?
            } else {
                return Ok(None);
            }
        }
    }))
}

/// A fresh policy of this name for a robot with `joints` joints:
///
/// * `none`: no avoidance; `gpm`, `gpm-fd`: GPM with the analytic or the finite-difference gradient;
/// * `gpm-steepest`, `gpm-steepest-min`: the box-constrained steepest ascent of GPM's barrier or of the
///   smallest clearance ([`GpmSteepest`]);
/// * `sweep`: [`Sweep`] with the constants chosen on the development family;
/// * `oracle-planner`: [`OraclePlanner`] searching 600 steps each way;
/// * `clairvoyant`: the beam search over the whole scenario ([`crate::clairvoyant`]), the default
///   settings and, where they fail, a beam four times as wide ([`crate::clairvoyant::yardstick_settings`]);
/// * `relaxed-clairvoyant`: the same search over relaxed commands, the shift's rate included
///   ([`crate::clairvoyant::relaxed_yardstick_settings`]); `mpc`: the search replanned every period
///   over a short horizon with the obstacles extrapolated at their measured velocity ([`crate::mpc`]);
/// * `model:DIR`: a trained model or an ensemble ([`ModelPolicy::load`]);
/// * `shield:NAME`: the policy `NAME` inside the safety [`Shield`] with a 2 mm floor;
/// * `cbf`, `cbf:NAME`: the CBF safety filter of the relaxed regime ([`crate::cbf`]) with the nominal
///   `phi_dot = 0` or the policy `NAME`; `priority`: the three-level task priority.
///
/// # Errors
/// [`Error::InvalidConfig`] naming the known policies for an unknown name; a model's loading errors.
pub fn by_name(name: &str, joints: usize) -> Result<Box<dyn NullSpacePolicy + Send>> {
    if let Some(policy) = of_any_kind::<spacebot_planner::kind::Planar>(name, joints, by_name)? {
        return Ok(policy);
    }
    Ok(match name {
        "gpm" => Box::new(Gpm::with_method(GpmConfig::default(), joints, GradientMethod::Analytic)),
        "gpm-fd" => Box::new(Gpm::with_method(GpmConfig::default(), joints, GradientMethod::FiniteDifference)),
        "gpm-steepest" => Box::new(GpmSteepest::new(Potential::Barrier, joints)),
        "gpm-steepest-min" => Box::new(GpmSteepest::new(Potential::MinClearance, joints)),
        "sweep" => Box::new(Sweep::new(SweepConfig::default(), joints)),
        "oracle-planner" => Box::new(OraclePlanner::new(OracleConfig::default())),
        other => return Err(Error::InvalidConfig { message: format!("unknown policy `{other}` (known: {NAMES})") }),
    })
}

/// A loaded model as it runs: a model trained inside the environment's safety filter runs inside it,
/// as it trained, under its own name.
fn deployed<K: spacebot_planner::kind::RobotKind>(model: ModelPolicy<K>) -> Result<Box<dyn NullSpacePolicy<K> + Send>> {
    Ok(if model.info().provenance.get(spacebot_rl::FILTER_KEY).map(String::as_str) == Some(spacebot_rl::FILTER_CBF) {
        let name = model.name().to_owned();
        Box::new(Filter::for_kind(Some(model), Method::Cbf, spacebot_rl::env_filter())?.named(name))
    } else {
        Box::new(model)
    })
}

/// What the benchmark needs from a kind of robot beyond [`RobotKind`]: its episodes (the planner's
/// [`spacebot_planner::episodes::Generate`]) and its policies by name. Both kinds run the same benchmark ([`crate::benchmark::benchmark_for`]).
pub trait BenchKind: spacebot_planner::kind::RobotKind + spacebot_planner::episodes::Generate {
    /// A fresh policy of this name ([`by_name`], [`by_name_spatial`]), behind the benchmark's
    /// perturbation if it has one.
    ///
    /// # Errors
    /// An unknown name; a perturbation on a kind that has none.
    fn policy(
        name: &str,
        joints: usize,
        perturb: Option<crate::perturb::PerturbConfig>,
    ) -> Result<Box<dyn NullSpacePolicy<Self> + Send>>;
}

impl BenchKind for spacebot_planner::kind::Planar {
    fn policy(
        name: &str,
        joints: usize,
        perturb: Option<crate::perturb::PerturbConfig>,
    ) -> Result<Box<dyn NullSpacePolicy + Send>> {
        let policy = by_name(name, joints)?;
        Ok(match perturb {
            Some(p) if !p.is_identity() => Box::new(crate::perturb::Perturbed::new(policy, p)?),
            _ => policy,
        })
    }
}

impl BenchKind for spacebot_planner::kind::Spatial {
    fn policy(
        name: &str,
        joints: usize,
        perturb: Option<crate::perturb::PerturbConfig>,
    ) -> Result<Box<dyn NullSpacePolicy<Self> + Send>> {
        if perturb.is_some_and(|p| !p.is_identity()) {
            return Err(Error::InvalidConfig {
                message: "the perturbations (--perturb) are the planar robot's; a spatial benchmark runs without"
                    .into(),
            });
        }
        by_name_spatial(name, joints)
    }
}
