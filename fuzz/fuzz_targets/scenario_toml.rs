#![no_main]
//! Fuzzes spacebot_tests::scenario_toml (see that harness).
libfuzzer_sys::fuzz_target!(|data: &[u8]| spacebot_tests::scenario_toml(data));
