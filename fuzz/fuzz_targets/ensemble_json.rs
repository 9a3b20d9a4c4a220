#![no_main]
//! Fuzzes spacebot_tests::ensemble_json (see that harness).
libfuzzer_sys::fuzz_target!(|data: &[u8]| spacebot_tests::ensemble_json(data));
