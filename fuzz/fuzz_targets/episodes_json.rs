#![no_main]
//! Fuzzes spacebot_tests::episodes_json (see that harness).
libfuzzer_sys::fuzz_target!(|data: &[u8]| spacebot_tests::episodes_json(data));
