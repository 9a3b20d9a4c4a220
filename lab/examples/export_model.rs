//! Copies the model of a training run (the save its CURRENT names: actor, config.toml, train.csv) into a
//! folder of its own with a model manifest, as the committed models are kept (no checkpoint).
//!
//! `cargo run -p spacebot-lab --example export_model -- RUN_DIR OUT_DIR`

use std::path::PathBuf;

use spacebot_rl::{ActorModel, Manifest, ManifestKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let [run, out] = &args[..] else { return Err("usage: export_model RUN_DIR OUT_DIR".into()) };
    let saved = spacebot_rl::io::resolve_saved(run)?;
    std::fs::create_dir_all(out)?;
    for name in ActorModel::FILES {
        std::fs::copy(saved.join(name), out.join(name))?;
    }
    Manifest::of_files(out, ManifestKind::Model, Some(spacebot_rl::CONFIG_VERSION), &ActorModel::FILES)?.save(out)?;
    // Loads as a model of its kind, hashes checked.
    if spacebot_rl::trained_robot(out)?.is_some() {
        spacebot_rl::ModelPolicy::<spacebot_planner::kind::Spatial>::load_for(out)?;
    } else {
        spacebot_rl::ModelPolicy::load(out)?;
    }
    println!("exported {} to {}", saved.display(), out.display());
    Ok(())
}
