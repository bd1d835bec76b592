#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mrmap::fuzzing::map_image(data);
});
