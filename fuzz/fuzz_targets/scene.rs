//! Scene parsing and validation on arbitrary bytes: as `vvsim` reads a file (UTF-8 with a
//! located error, a byte-order mark dropped), then `Scene::check` (every rule, no texture
//! built) and, for texts that pass, `Scene::parse` at a small size (textures an object uses
//! are built: their size is bounded by validation). Any panic is a bug.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = vv_scene::input::text_of(data.to_vec(), "fuzz.ron") else {
        return;
    };
    let base = std::path::Path::new("/nonexistent-fuzz-base");
    if vv_scene::Scene::check(&src, "fuzz.ron", base).is_ok() {
        let _ = vv_scene::Scene::parse(&src, "fuzz.ron", base, Some((4, 4)));
    }
});
