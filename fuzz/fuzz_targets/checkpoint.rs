#![no_main]
//! Fuzzes spacebot_tests::checkpoint (see that harness).
libfuzzer_sys::fuzz_target!(|data: &[u8]| spacebot_tests::checkpoint(data));
