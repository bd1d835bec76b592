#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mrmap::fuzzing::scan_log(data);
});
