//! Architecture files on arbitrary bytes: parsing, validation and `--set` overrides. Any
//! panic is a bug.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = vv_scene::input::text_of(data.to_vec(), "fuzz.ron") else {
        return;
    };
    if let Ok(a) = vv_pipeline::ArchConfig::parse(&src, "fuzz.ron") {
        let _ = a.with_overrides(&["cycle.pipelines=2"]);
    }
});
