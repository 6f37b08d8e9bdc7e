//! `vvsim check`: validates a scene or an architecture file (with `--set` overrides).

use crate::load::looks_like_arch;
use crate::{fail, Fail};
use std::path::Path;
use vv_pipeline::ArchConfig;
use vv_scene::Scene;

/// Checks `file`: an architecture file with `--arch` or when it has a `datapath:` key, else a
/// scene.
pub(crate) fn check(file: &Path, arch: bool, set: &[String]) -> Result<(), Fail> {
    let is_arch = arch
        || std::fs::read_to_string(file)
            .map(|s| looks_like_arch(&s))
            .unwrap_or(false);
    if is_arch {
        ArchConfig::load(file)?.with_overrides(set)?;
    } else {
        if let Some(s) = set.first() {
            return Err(fail(format!(
                "--set {s}: {} is a scene; --set overrides fields of an architecture file (check --arch FILE)",
                file.display()
            )));
        }
        Scene::load(file)?;
    }
    if set.is_empty() {
        println!("{}: ok", file.display());
    } else {
        println!("{} with --set {}: ok", file.display(), set.join(" --set "));
    }
    Ok(())
}
