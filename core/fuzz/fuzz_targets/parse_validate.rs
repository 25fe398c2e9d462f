//! Fuzz target: raw bytes → parse → normalize → validate → compile, for every scene and
//! schedule. Must never panic; an accepted plan must compile and re-validate identically.
#![no_main]
use guidefetch_core::validate::fuzz_check_one as check_one;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    check_one(data);
});
