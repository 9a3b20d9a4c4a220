//! `cargo xtask reproduce --quick --retrain` end to end: the report.json schema of SPEC section 10 and
//! every figure a valid PNG.

use std::path::Path;

/// A PNG: the signature, an IHDR chunk first with non-zero size, an IEND chunk last, and chunk lengths
/// that add up to the file.
fn assert_valid_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}: not a PNG signature", path.display());
    let mut at = 8;
    let mut first = true;
    let mut last = String::new();
    while at + 8 <= bytes.len() {
        let len = u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]) as usize;
        let kind = String::from_utf8_lossy(&bytes[at + 4..at + 8]).to_string();
        if first {
            assert_eq!(kind, "IHDR", "{}", path.display());
            let w = u32::from_be_bytes([bytes[at + 8], bytes[at + 9], bytes[at + 10], bytes[at + 11]]);
            let h = u32::from_be_bytes([bytes[at + 12], bytes[at + 13], bytes[at + 14], bytes[at + 15]]);
            assert!(w > 100 && h > 100, "{}: {w} x {h}", path.display());
            first = false;
        }
        at += 12 + len;
        last = kind;
    }
    assert_eq!(at, bytes.len(), "{}: chunks do not add up to the file", path.display());
    assert_eq!(last, "IEND", "{}: truncated", path.display());
}

#[test]
fn quick_reproduce_writes_the_report_schema_and_valid_figures() {
    let out = std::env::temp_dir().join(format!("spacebot-reproduce-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["reproduce", "--quick", "--retrain", "--out"])
        .arg(&out)
        .status()
        .expect("xtask runs");
    assert!(status.success());

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["schema"], 1);
    assert_eq!(report["quick"], true);
    assert!(report["git_rev"].is_string() && report["model"].is_string() && report["seed"].is_u64());
    for strategy in ["curriculum", "random_init"] {
        let e1 = &report["e1"][strategy];
        let epochs = e1["epochs"].as_u64().unwrap() as usize;
        assert!(epochs > 0);
        for key in ["success", "return_mean", "return_min", "return_max"] {
            assert_eq!(e1[key].as_array().unwrap().len(), epochs, "e1.{strategy}.{key}");
        }
    }
    let e2 = report["e2"].as_array().unwrap();
    let counts: Vec<u64> = e2.iter().map(|r| r["obstacles"].as_u64().unwrap()).collect();
    assert_eq!(counts, vec![1, 2, 3, 5]);
    for r in e2 {
        let s = r["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&s) && r["episodes"].as_u64().unwrap() > 0);
    }
    for kind in ["base_mass", "payload_mass"] {
        for r in report["e3"][kind].as_array().unwrap() {
            for key in ["mass_kg", "success_rate", "return_mean"] {
                assert!(r[key].is_number(), "e3.{kind}.{key}");
            }
            assert!(r["episodes"].as_u64().unwrap() > 0);
        }
    }
    for d in ["free", "near-start"] {
        let e4 = &report["e4"][d];
        assert!(e4["episodes"].as_u64().unwrap() > 0 && e4["oracle_feasible"].is_number());
        for m in ["rl", "gpm", "gpm_fd"] {
            assert!(e4[m]["success_rate"].is_number() && e4[m]["step_us_median"].as_f64().unwrap() > 0.0, "e4.{d}.{m}");
        }
        assert!(e4["both_succeeded"].is_u64());
    }
    let e5 = &report["e5"];
    assert!((e5["no_avoidance"]["first_breach_s"].as_f64().unwrap() - 11.9).abs() < 0.11);
    assert!((e5["no_avoidance"]["collision_s"].as_f64().unwrap() - 27.5).abs() < 0.11);
    for p in ["rl", "gpm"] {
        assert!(e5[p]["min_clearance_m"].is_number() && e5[p]["max_ee_error_m"].is_number());
    }

    // The relaxed regime: three distributions at 0 and 10 mm, the filters and the planners, and E5
    // under the CBF filter.
    let relaxed = report["relaxed"].as_array().unwrap();
    assert_eq!(relaxed.len(), 6);
    for r in relaxed {
        assert!(r["success_rate"]["cbf"]["estimate"].is_number(), "{r}");
        assert!(r["collisions"]["priority"].is_u64());
        // In the tube the planners leave it rather than collide (issue 37).
        if r["tube_mm"] == 10.0 {
            assert_eq!(r["collisions"]["mpc"], 0, "{r}");
            assert_eq!(r["collisions"]["relaxed-clairvoyant"], 0, "{r}");
        }
    }
    assert_eq!(report["e5_cbf_10mm"]["collision"], false);
    // The spatial arm (issue 38): its own ceiling and the classical methods on both static
    // distributions; the shield keeps `sweep` from colliding.
    let spatial = report["spatial"]["benchmarks"].as_array().unwrap();
    assert_eq!(spatial.len(), 2);
    for b in spatial {
        assert!(b["ceiling"]["estimate"].is_number() && b["episodes"].as_u64().unwrap() > 0, "{b}");
        assert!(b["success_rate"]["gpm-steepest"]["estimate"].is_number(), "{b}");
        assert_eq!(b["collisions"]["shield:sweep"], 0, "{b}");
    }
    // The filters in a 10 mm tube on the spatial arm: the CBF filter touches nothing.
    let tube = &report["spatial"]["tube_10mm"];
    assert!(tube["success_rate"]["priority"]["estimate"].is_number(), "{tube}");
    assert_eq!(tube["collisions"]["cbf"], 0, "{tube}");
    assert!(report["e5_cbf_10mm"]["max_deviation_m"].as_f64().unwrap() <= 0.01);

    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let mut figures = 0;
    for entry in std::fs::read_dir(&out).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "png") {
            assert_valid_png(&path);
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            assert!(md.contains(&format!("]({name})")), "report.md does not embed {name}");
            figures += 1;
        }
    }
    assert!(figures >= 14, "{figures} figures");
    for csv in ["e1_curriculum.csv", "e1_random_init.csv", "e2.csv", "e3.csv", "e4.csv", "e5_trajectory_rl.csv"] {
        assert!(out.join(csv).exists(), "{csv}");
    }
    let episodes: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("episodes.json")).unwrap()).unwrap();
    assert_eq!(episodes["distribution"], "free");
    assert!(!episodes["episodes"].as_array().unwrap().is_empty());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn agents_beyond_the_paper_are_evaluated_on_the_same_episodes() {
    // The committed agents, with the curriculum agent also filed as an agent beyond the paper: its E4
    // and E5 numbers must then equal the main agent's, episode set and oracle verdicts being shared.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let dir = std::env::temp_dir().join(format!("spacebot-beyond-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for (from, to) in [("curriculum", "curriculum"), ("random-init", "random-init"), ("curriculum", "beyond/copy")] {
        std::fs::create_dir_all(dir.join("models").join(to)).unwrap();
        for file in ["actor.json", "actor.safetensors", "train.csv", "config.toml"] {
            std::fs::copy(root.join(from).join(file), dir.join("models").join(to).join(file)).unwrap();
        }
    }
    let out = dir.join("out");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["reproduce", "--quick", "--models"])
        .arg(dir.join("models"))
        .arg("--out")
        .arg(&out)
        .status()
        .expect("xtask runs");
    assert!(status.success());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let beyond = report["beyond"].as_array().unwrap();
    assert_eq!(beyond.len(), 1);
    assert_eq!(beyond[0]["name"], "copy");
    for d in ["free", "near-start"] {
        assert_eq!(beyond[0]["e4"][d]["success_rate"], report["e4"][d]["rl"]["success_rate"], "E4 {d}");
    }
    assert_eq!(beyond[0]["e5"]["min_clearance_m"], report["e5"]["rl"]["min_clearance_m"]);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Beyond the paper") && md.contains("e5_beyond_copy.png"));
    assert_valid_png(&out.join("e5_beyond_copy.png"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_benchmark_at_several_obstacle_counts_writes_each_count_a_summary_and_the_bars() {
    let out = std::env::temp_dir().join(format!("spacebot-bench-counts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["benchmark", "--policies", "none,gpm-steepest", "--distribution", "moving", "--obstacles", "1,2"])
        .args(["--sets", "1", "--episodes", "6", "--latency-episodes", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    for count in [1, 2] {
        let md = std::fs::read_to_string(out.join(format!("obstacles-{count}/benchmark.md"))).unwrap();
        assert!(md.contains(&format!("({count} obstacle(s))")), "{md}");
    }
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("| 1 obstacle(s) | 2 obstacle(s) |"), "{summary}");
    // Standing still lets every accepted moving episode collide.
    assert!(summary.contains("| `none` | 0.0% (0.0-"), "{summary}");
    assert_valid_png(&out.join("success-by-obstacles.png"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_robustness_set_runs_every_setting_and_tabulates_the_losses() {
    let out = std::env::temp_dir().join(format!("spacebot-bench-robust-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["benchmark", "--policies", "none,gpm-steepest", "--distribution", "moving", "--robustness"])
        .args(["--sets", "1", "--episodes", "6", "--latency-episodes", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let table = std::fs::read_to_string(out.join("robustness.md")).unwrap();
    assert!(
        table.contains(
            "| clean | position-1mm | q-0.1deg | latency-1 | latency-2 | position-1mm-latency-1 | worst loss |"
        ),
        "{table}"
    );
    assert!(table.contains("| `none` | 0.0% (0.0-"), "{table}");
    let md = std::fs::read_to_string(out.join("robustness-position-1mm-latency-1/benchmark.md")).unwrap();
    assert!(md.contains("noise") || md.contains("late"), "{md}");
    let _ = std::fs::remove_dir_all(&out);
}
