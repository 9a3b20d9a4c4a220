//! Cross-crate tests of the spacebot workspace live in `tests/tests/`. This library holds the fuzzing
//! harnesses: one function per loader of user files, each taking arbitrary bytes and returning without
//! panicking whatever they hold. The cargo-fuzz targets in `fuzz/` call them, and the stable test
//! `tests/tests/fuzz_corpus.rs` replays the committed corpus (`fuzz/corpus/<target>/`) through them.
//! [`alloc`] is the counting allocator of the allocation tests; [`modules`] reads a crate's module graph.

pub mod alloc;
pub mod modules;
use std::path::PathBuf;

use spacebot_dyn::{FreeFloatingRobot, RobotDescription};
use spacebot_planner::episodes::EpisodeSet;
use spacebot_planner::{Scenario, Simulator, ZeroPolicy};
use spacebot_rl::io::TensorFile;
use spacebot_rl::{ENSEMBLE_FILE, ModelPolicy, Trainer};

/// A harness: arbitrary bytes in, no panic out.
pub type Harness = fn(&[u8]);

/// The fuzz targets, by name (the `fuzz/fuzz_targets/<name>.rs` files and corpus folders).
pub const TARGETS: [(&str, Harness); 8] = [
    ("robot_toml", robot_toml),
    ("urdf", urdf),
    ("scenario_toml", scenario_toml),
    ("episodes_json", episodes_json),
    ("actor", actor),
    ("ensemble_json", ensemble_json),
    ("checkpoint", checkpoint),
    ("safetensors", safetensors),
];

/// Splits `data` into two files: a little-endian `u32` length of the first (modulo what is left),
/// then the first, then the second. [`pack`] is the inverse.
pub fn unpack(data: &[u8]) -> (&[u8], &[u8]) {
    if data.len() < 4 {
        return (data, &[]);
    }
    let (head, rest) = data.split_at(4);
    let n = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize % (rest.len() + 1);
    rest.split_at(n)
}

/// The input of a two-file target for the files `a` and `b`.
pub fn pack(a: &[u8], b: &[u8]) -> Vec<u8> {
    let mut out = (a.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(a);
    out.extend_from_slice(b);
    out
}

/// A scratch folder of this process and thread, emptied.
fn scratch() -> PathBuf {
    let thread = format!("{:?}", std::thread::current().id()).replace(|c: char| !c.is_ascii_alphanumeric(), "");
    let dir = std::env::temp_dir().join(format!("spacebot-fuzz-{}-{thread}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir
}

/// A robot file: parsed, validated, and built into a robot.
pub fn robot_toml(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(description) = RobotDescription::from_toml_str(text)
    {
        let _ = FreeFloatingRobot::new(description);
    }
}

/// A spatial robot's URDF text (default settings), then its kinematics at the middle of its limits.
pub fn urdf(data: &[u8]) {
    use spacebot_dyn::spatial::{SpatialJacobian, SpatialRobot, SpatialState, urdf};
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(description) = urdf::from_urdf_str(text, None, Default::default()) else { return };
    let Ok(robot) = SpatialRobot::new(description) else { return };
    let q = robot
        .q_min()
        .zip_map(robot.q_max(), |lo, hi| if lo.is_finite() && hi.is_finite() { 0.5 * (lo + hi) } else { 0.0 });
    let state = SpatialState::new(spacebot_dyn::math::Iso3::identity(), q);
    let mut jacobian = SpatialJacobian::new(&robot);
    let _ = jacobian.update(&robot, &state);
}

/// A scenario file: parsed and validated; a short valid one is also run without avoidance.
pub fn scenario_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    // Robot paths would read arbitrary files: only the built-in robots.
    if text.contains(".toml") {
        return;
    }
    if let Ok(scenario) = Scenario::from_toml_str(text)
        && scenario.steps <= 20
        && let Ok(mut sim) = Simulator::new(scenario)
    {
        let _ = sim.run(&mut ZeroPolicy);
    }
    // The same text as a spatial scenario, on the committed spacebot7 (whatever robot it names).
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/spacebot7.urdf");
    if let Ok(scenario) = Scenario::<spacebot_planner::Spatial>::parse_toml_with_robot(text, urdf)
        && scenario.steps <= 20
        && let Ok(mut sim) = Simulator::new(scenario)
    {
        let _ = sim.run(&mut ZeroPolicy);
    }
}

/// An `episodes.json`.
pub fn episodes_json(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = EpisodeSet::from_json_str(text);
    }
}

/// A scratch folder holding the two files `names` of `data` ([`unpack`]).
fn two_files(data: &[u8], names: [&str; 2]) -> PathBuf {
    let (first, second) = unpack(data);
    let dir = scratch();
    std::fs::write(dir.join(names[0]), first).expect("scratch write");
    std::fs::write(dir.join(names[1]), second).expect("scratch write");
    dir
}

/// A model folder: `actor.json` and `actor.safetensors` ([`unpack`]), loaded as a policy.
pub fn actor(data: &[u8]) {
    let _ = ModelPolicy::load(&two_files(data, ["actor.json", "actor.safetensors"]));
}

/// An ensemble folder's `ensemble.json` (its members resolved against a folder of nothing).
pub fn ensemble_json(data: &[u8]) {
    let dir = scratch();
    std::fs::write(dir.join(ENSEMBLE_FILE), data).expect("scratch write");
    let _ = ModelPolicy::load(&dir);
}

/// A checkpoint: `checkpoint.json` and `checkpoint.safetensors` ([`unpack`]), resumed.
pub fn checkpoint(data: &[u8]) {
    let _ = Trainer::resume(&two_files(data, ["checkpoint.json", "checkpoint.safetensors"]));
}

/// A safetensors file: the header checked, each tensor read as `f32` of its own shape, the metadata.
pub fn safetensors(data: &[u8]) {
    let Ok(file) = TensorFile::from_bytes(std::path::Path::new("fuzz.safetensors"), data.to_vec()) else { return };
    let _ = file.meta("format");
    if let Ok(parsed) = ::safetensors::SafeTensors::deserialize(data) {
        for (name, view) in parsed.tensors() {
            let _ = file.get(&name, view.shape());
        }
    }
}
