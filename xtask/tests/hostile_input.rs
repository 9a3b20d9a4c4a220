//! The command line as a hostile but ordinary user drives it: every bad input is a clear error (exit
//! code 1 or 2, never a panic's 101 or an abort), refused before any work, and nothing is overwritten.

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spacebot-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `cargo xtask ARGS`; returns (exit code, stdout + stderr).
fn xtask(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_xtask")).args(args).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code().unwrap_or(-1), text)
}

/// Asserts a clean failure whose message contains every one of `needles`.
fn refused(args: &[&str], needles: &[&str]) {
    let (code, text) = xtask(args);
    assert!(code == 1 || code == 2, "{args:?}: exit {code} (a panic is 101, an abort 134):\n{text}");
    assert!(!text.contains("panicked"), "{args:?} panicked:\n{text}");
    for needle in needles {
        assert!(text.contains(needle), "{args:?}: the message does not name {needle:?}:\n{text}");
    }
}

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

/// A copy of the committed curriculum model in `dir/name`.
fn model_copy(dir: &Path, name: &str) -> PathBuf {
    let to = dir.join(name);
    std::fs::create_dir_all(&to).unwrap();
    for file in ["actor.json", "actor.safetensors", "config.toml", "train.csv", "manifest.json"] {
        std::fs::copy(models().join("curriculum").join(file), to.join(file)).unwrap();
    }
    to
}

#[test]
fn train_distil_and_ensemble_refuse_an_out_that_holds_a_model() {
    let dir = scratch("clobber");
    let model = model_copy(&dir, "model");
    let before = std::fs::read(model.join("actor.safetensors")).unwrap();
    let out = model.to_str().unwrap();
    refused(&["train", "--epochs", "1", "--out", out], &["already holds", "--force"]);
    refused(&["distil", "--teacher", out, "--out", out], &["already holds", "--force"]);
    refused(&["ensemble", "--out", out, out], &["already holds", "--force"]);
    assert_eq!(std::fs::read(model.join("actor.safetensors")).unwrap(), before, "the model was touched");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn huge_and_impossible_counts_are_errors_that_name_their_maximum() {
    refused(&["evaluate", "--episodes", "18446744073709551615"], &["episodes", "maximum"]);
    refused(&["evaluate", "--episodes", "100000000000"], &["episodes", "maximum"]);
    refused(&["evaluate", "--obstacles", "1000", "--episodes", "1"], &["obstacles", "maximum"]);
    refused(&["train", "--epochs", "0", "--out", scratch("epochs0").to_str().unwrap()], &["epochs"]);
    let dir = scratch("steps");
    let scenario = dir.join("long.toml");
    std::fs::write(
        &scenario,
        "name = \"long\"\nrobot = \"paper\"\nsteps = 100000000000\n[initial]\nbase = [-0.2, 0.0]\nq_deg = [20.0, -130.0, \
         140.0]\n[task]\nkind = \"hold\"\n",
    )
    .unwrap();
    refused(
        &["simulate", "--scenario", scenario.to_str().unwrap(), "--out", dir.to_str().unwrap()],
        &["steps", "maximum"],
    );
    // An actor.json with an absurd width.
    let model = model_copy(&dir, "wide");
    std::fs::remove_file(model.join("manifest.json")).unwrap();
    let text = std::fs::read_to_string(model.join("actor.json")).unwrap();
    let hidden = text.lines().find(|l| l.contains("\"hidden\"")).unwrap().to_string();
    std::fs::write(model.join("actor.json"), text.replace(&hidden, "  \"hidden\": 1000000000000,")).unwrap();
    let policy = format!("model:{}", model.display());
    refused(&["evaluate", "--policy", &policy, "--episodes", "1"], &["hidden", "4096"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn over_long_arrays_and_unsafe_names_in_a_scenario_are_errors() {
    let dir = scratch("scenario");
    let write = |name: &str, body: &str| {
        let path = dir.join(name);
        std::fs::write(&path, body).unwrap();
        path
    };
    let good = "name = \"fine\"\nrobot = \"paper\"\nsteps = 5\n[initial]\nbase = [-0.2, 0.0]\nq_deg = [20.0, -130.0, \
                140.0]\n[task]\nkind = \"hold\"\n";
    let out = dir.join("out");
    let run = |path: &Path| xtask(&["simulate", "--scenario", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let (code, text) = run(&write("good.toml", good));
    assert_eq!(code, 0, "{text}");
    let long_base = write("base.toml", &good.replace("base = [-0.2, 0.0]", "base = [-0.2, 0.0, 30.0]"));
    refused(&["simulate", "--scenario", long_base.to_str().unwrap()], &["exactly 2"]);
    let escape = write("escape.toml", &good.replace("name = \"fine\"", "name = \"../../x\""));
    refused(&["simulate", "--scenario", escape.to_str().unwrap(), "--out", out.to_str().unwrap()], &["name"]);
    assert!(!dir.join("x_none.csv").exists() && !dir.parent().unwrap().join("x_none.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn model_names_a_folder_not_any_file() {
    refused(
        &["evaluate", "--policy", &format!("model:{}", models().join("curriculum/train.csv").display())],
        &["not a model"],
    );
}

#[test]
fn resume_refuses_options_that_conflict_with_the_checkpoint() {
    let dir = scratch("resume");
    let run = dir.join("run");
    let config = dir.join("tiny.toml");
    std::fs::write(
        &config,
        "epochs = 1\nepisodes_per_epoch = 1\ntest_episodes = 1\nmax_steps = 10\nfree_eval_every = 0\n[sac]\nhidden = \
         8\nbatch_size = 8\nbuffer_size = 100\n[explore]\nwarmup_steps = 10\n",
    )
    .unwrap();
    let run_s = run.to_str().unwrap();
    let (code, text) =
        xtask(&["train", "--config", config.to_str().unwrap(), "--out", run_s, "--no-ceiling", "--seed", "3"]);
    assert_eq!(code, 0, "{text}");
    // A second new run into the same folder is refused and points at --resume.
    refused(&["train", "--config", config.to_str().unwrap(), "--out", run_s], &["--resume"]);
    refused(&["train", "--resume", run_s, "--seed", "4"], &["--seed 4", "conflict"]);
    refused(&["train", "--resume", run_s, "--strategy", "random-init"], &["--strategy"]);
    // Extending the run is not a conflict.
    let (code, text) = xtask(&["train", "--resume", run_s, "--epochs", "2", "--no-ceiling", "--seed", "3"]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("save-"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_episode_rule_that_cannot_hold_is_refused_before_any_work() {
    // Without an obstacle no episode can be accepted; refused at once, not after a minute of draws.
    let started = std::time::Instant::now();
    refused(
        &["evaluate", "--distribution", "moving", "--obstacles", "0", "--episodes", "5"],
        &["moving", "at least one obstacle"],
    );
    refused(
        &["evaluate", "--distribution", "free", "--obstacles", "0", "--episodes", "5"],
        &["free", "at least one obstacle"],
    );
    // Not a speed assertion: a sanity bound far above a refusal and far below the draws it replaced.
    assert!(started.elapsed().as_secs() < 30);
}

#[test]
fn json_output_is_the_json_alone_on_stdout() {
    let dir = scratch("json");
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args([
            "evaluate",
            "--policy",
            "gpm",
            "--episodes",
            "3",
            "--threads",
            "1",
            "--json",
            "--out",
            dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON document");
    assert_eq!(value["episodes"], 3);
    assert!(String::from_utf8_lossy(&out.stderr).contains("wrote"), "the file written is still reported, on stderr");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_tube_is_refused_naming_its_value_before_any_work() {
    for (command, extra) in
        [("evaluate", &["--episodes", "5"][..]), ("simulate", &[][..]), ("benchmark", &["--policies", "cbf"][..])]
    {
        for bad in ["-1", "NaN", "inf", "50.5"] {
            let mut args = vec![command, "--tube-mm", bad, "--out"];
            let out = scratch(&format!("tube-{command}"));
            let out = out.to_string_lossy().into_owned();
            args.push(&out);
            args.extend_from_slice(extra);
            refused(&args, &["--tube-mm", bad]);
        }
    }
    // A filter that does not exist is refused naming the known ones.
    refused(&["evaluate", "--policy", "cbf:cbf", "--episodes", "5"], &["a filter does not nest"]);
}

#[test]
fn a_spatial_simulate_names_what_it_lacks_and_writes_the_spatial_csv() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let urdf = root.join("robots/spacebot7.urdf");
    let scenario = root.join("scenarios/spacebot7-moving.toml");
    let (urdf, scenario) = (urdf.to_str().unwrap(), scenario.to_str().unwrap());
    let dir = scratch("spatial");
    let out = dir.to_str().unwrap();
    refused(&["simulate", "--robot", urdf, "--out", out], &["--scenario", "spatial"]);
    refused(&["simulate", "--robot", "no/such.urdf", "--scenario", scenario, "--out", out], &["no/such.urdf"]);
    refused(
        &["simulate", "--robot", urdf, "--scenario", scenario, "--policy", "oracle-planner", "--out", out],
        &["oracle-planner", "gpm-steepest"],
    );
    // E5's neighbourhood is the planar scene's; the planar-only methods are named.
    refused(&["evaluate", "--robot", urdf, "--distribution", "e5-family", "--episodes", "2"], &["e5-family", "planar"]);
    refused(
        &["benchmark", "--robot", urdf, "--policies", "gpm-fd", "--sets", "1", "--episodes", "2", "--out", out],
        &["gpm-fd", "spatial"],
    );
    // A planar scenario file is not a spatial one: its base has two coordinates.
    let planar = dir.join("planar.toml");
    std::fs::write(&planar, "name = \"p\"\nrobot = \"paper\"\nsteps = 5\n[initial]\nbase = [-0.2, 0.0]\nq_deg = [20.0, -130.0, 140.0]\n[task]\nkind = \"hold\"\n").unwrap();
    refused(&["simulate", "--robot", urdf, "--scenario", planar.to_str().unwrap(), "--out", out], &["3 numbers"]);
    let (code, text) = xtask(&["simulate", "--robot", urdf, "--scenario", scenario, "--policy", "gpm", "--out", out]);
    assert_eq!(code, 0, "{text}");
    let csv = std::fs::read_to_string(dir.join("spacebot7-moving_gpm.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("t,x_b,y_b,z_b,qw_b,qx_b,qy_b,qz_b,q1,"), "{header}");
    assert!(header.contains(",x_e_des,y_e_des,z_e_des,orientation_error,ox1,oy1,oz1,clearance_base,"), "{header}");
    assert_eq!(csv.lines().count(), 452);
    assert!(dir.join("spacebot7-moving_gpm.png").exists() && dir.join("spacebot7-moving_gpm.svg").exists());
    // The CBF filter in a tube runs in space through the same command.
    let (code, text) = xtask(&[
        "simulate",
        "--robot",
        urdf,
        "--scenario",
        scenario,
        "--policy",
        "cbf",
        "--tube-mm",
        "10",
        "--out",
        out,
    ]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("no collision") && text.contains("inside the tube throughout"), "{text}");
    // `train --robot`: what space lacks is refused by name before the output folder is touched.
    let run = dir.join("run");
    let run = run.to_str().unwrap();
    refused(&["train", "--robot", urdf, "--out", run], &["curriculum", "random-init"]);
    refused(&["train", "--robot", "no/such.urdf", "--strategy", "random-init", "--out", run], &["no/such.urdf"]);
    assert!(!Path::new(run).exists());
    // A spatial run resumes as one, and refuses another robot beside --resume.
    let (code, text) =
        xtask(&["train", "--robot", urdf, "--strategy", "random-init", "--epochs", "1", "--no-ceiling", "--out", run]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("robot "), "{text}");
    refused(&["train", "--resume", run, "--robot", "other.urdf", "--epochs", "2"], &["--robot other.urdf"]);
    let (code, text) = xtask(&["train", "--resume", run, "--epochs", "2", "--no-ceiling"]);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("done: 2 epochs"), "{text}");
    // Its model drives the spatial arm and is refused on the plane.
    let model = format!("model:{run}");
    let (code, text) = xtask(&["evaluate", "--robot", urdf, "--policy", &model, "--episodes", "2"]);
    assert_eq!(code, 0, "{text}");
    refused(&["evaluate", "--policy", &model, "--episodes", "2"], &["cannot drive a planar robot"]);
    let _ = std::fs::remove_dir_all(&dir);
}
