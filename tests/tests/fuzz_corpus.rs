//! Replays the committed fuzzing corpus (`fuzz/corpus/<target>/`, seeds and every crash found) through
//! the harnesses on the stable toolchain: no input may panic.

use std::path::Path;

#[test]
fn every_committed_fuzz_input_loads_or_is_refused_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    for (target, harness) in spacebot_tests::TARGETS {
        let dir = root.join(target);
        let mut inputs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        assert!(!inputs.is_empty(), "{target}: no corpus");
        for input in inputs {
            let data = std::fs::read(&input).unwrap();
            if std::panic::catch_unwind(|| harness(&data)).is_err() {
                panic!("{target}: {} panicked", input.display());
            }
        }
    }
}
