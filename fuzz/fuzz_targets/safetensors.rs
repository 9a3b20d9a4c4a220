#![no_main]
//! Fuzzes spacebot_tests::safetensors (see that harness).
libfuzzer_sys::fuzz_target!(|data: &[u8]| spacebot_tests::safetensors(data));
