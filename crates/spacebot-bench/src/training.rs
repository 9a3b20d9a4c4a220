//! One training run driven to its end or to a stop, with the oracle's hooks attached: the loop that
//! `cargo xtask train` and Python's `spacebot.train` share. It saves every `checkpoint_every` epochs, at
//! each snapshot epoch and at the end, and on a stop it saves the exact checkpoint a resume continues.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use spacebot_rl::{CeilingOracle, EpochOutcome, EpochRow, TrainKind, Trainer};

use crate::ceiling::{OracleCeiling, OracleRelabel};
use crate::error::Result;

/// How a driven run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Driven {
    /// Every epoch ran; the final save is made.
    Finished,
    /// `stop` was raised; the checkpoint of where it stood is saved.
    Interrupted,
}

/// Runs `trainer`'s remaining epochs into `out` (the run's folder, claimed by the caller), with the
/// oracle ceiling of the test episodes unless `ceiling` is false and the guide when the configuration
/// asks for it. `on_epoch(row, trainer, saved)` follows each epoch (`saved`: a save was made after it).
/// `stop` is polled between episodes.
///
/// # Errors
/// The trainer's and the saves' errors (a diverged run stops before it is saved).
pub fn drive<K: TrainKind>(
    trainer: &mut Trainer<K>,
    out: &Path,
    revision: &str,
    ceiling: bool,
    stop: &AtomicBool,
    mut on_epoch: impl FnMut(&EpochRow, &Trainer<K>, bool),
) -> Result<Driven> {
    // What a killed save left behind (temporaries, a save the pointer never reached).
    Trainer::clean_leftovers(out)?;
    // The guide is not part of a checkpoint: attach it for new and resumed runs alike.
    OracleRelabel::attach(trainer);
    let config = trainer.config().clone();
    let mut oracle = OracleCeiling::<K>::for_kind(config.max_steps);
    while !trainer.finished() {
        let hook: Option<&mut dyn CeilingOracle<K>> = if ceiling { Some(&mut oracle) } else { None };
        match trainer.run_epoch(hook, stop)? {
            EpochOutcome::Finished(row) => {
                let due = row.epoch.is_multiple_of(config.checkpoint_every.max(1))
                    || config.snapshot_due(row.epoch)
                    || trainer.finished();
                if due {
                    trainer.save(out, revision)?;
                }
                on_epoch(&row, trainer, due);
            }
            EpochOutcome::Interrupted => {
                trainer.save(out, revision)?;
                return Ok(Driven::Interrupted);
            }
        }
    }
    Ok(Driven::Finished)
}
