//! `vvsim merge DIR... --out DIR`: the points of several folders of one sweep (shards, or a
//! crashed sweep and its resume) gathered into one folder and one table. Folders of different
//! sweeps are refused (naming what differs), and so is a point two folders hold with
//! different results (`host` aside); missing points are listed.

use crate::cmd_sweep::{point_dir, prepare_dir, read_outcome, write_results, Tabulate};
use crate::io::write_atomic;
use crate::{fail, Fail};
use serde_json::Value;
use std::path::{Path, PathBuf};
use vv_sweep::manifest::{differences, Manifest, MANIFEST};

fn manifest(dir: &Path) -> Result<Manifest, Fail> {
    let p = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| fail(format!("{}: {e} (not a sweep folder?)", p.display())))?;
    serde_json::from_str(&text).map_err(|e| fail(format!("{}: {e}", p.display())))
}

/// A point's files, for comparison: report.json without `host`, and failure.json.
fn comparable(dir: &Path, id: &str) -> (Option<Value>, Option<Value>) {
    let d = point_dir(dir, id);
    let read = |f: &str| -> Option<Value> {
        serde_json::from_str(&std::fs::read_to_string(d.join(f)).ok()?).ok()
    };
    let mut r = read("report.json");
    if let Some(Value::Object(m)) = &mut r {
        m.remove("host");
    }
    (r, read("failure.json"))
}

/// Copies a complete point's folder into `out`, `report.json` (what makes it complete) last.
fn copy_point(from: &Path, out: &Path, id: &str) -> Result<(), Fail> {
    let (src, dst) = (point_dir(from, id), point_dir(out, id));
    std::fs::create_dir_all(&dst).map_err(|e| fail(format!("{}: {e}", dst.display())))?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&src)
        .map_err(|e| fail(format!("{}: {e}", src.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && !p.to_string_lossy().contains(".tmp"))
        .collect();
    files.sort_by_key(|p| (p.file_name().is_some_and(|n| n == "report.json"), p.clone()));
    for f in files {
        let name = f.file_name().expect("a file name");
        let to = dst.join(name);
        let tmp = vv_scene::frame::tmp_path(&to);
        std::fs::copy(&f, &tmp).map_err(|e| fail(format!("{}: {e}", f.display())))?;
        std::fs::rename(&tmp, &to).map_err(|e| fail(format!("{}: {e}", to.display())))?;
    }
    Ok(())
}

/// `vvsim merge`.
pub(crate) fn merge(dirs: &[PathBuf], out: &Path) -> Result<(), Fail> {
    if dirs.is_empty() {
        return Err(fail("vvsim merge: name at least one sweep folder".into()));
    }
    let first = manifest(&dirs[0])?;
    if first.search {
        return Err(fail(format!(
            "{}: a search's folder is made by one process; there is nothing to merge",
            dirs[0].display()
        )));
    }
    for d in &dirs[1..] {
        let m = manifest(d)?;
        let diff = differences(&first.definition, &m.definition);
        if !diff.is_empty() {
            return Err(fail(format!(
                "{} and {} are folders of different sweeps: {}",
                dirs[0].display(),
                d.display(),
                diff.iter().take(4).cloned().collect::<Vec<_>>().join("; ")
            )));
        }
    }
    prepare_dir(out, &first, "the sweep")?;
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    let out_c = canon(out);
    let mut copied = 0;
    for d in dirs {
        let same = canon(d) == out_c;
        for p in &first.points {
            if read_outcome(d, p).is_none() {
                continue;
            }
            if read_outcome(out, p).is_some() {
                if !same && comparable(d, &p.id) != comparable(out, &p.id) {
                    return Err(fail(format!(
                        "point {}: {} and {} hold different results (report.json apart from host, or failure.json); refusing to merge",
                        p.id,
                        d.display(),
                        out.display()
                    )));
                }
                continue;
            }
            copy_point(d, out, &p.id)?;
            copied += 1;
        }
        let src = d.join("sweep.ron");
        if !same && src.exists() && !out.join("sweep.ron").exists() {
            let text = std::fs::read_to_string(&src)
                .map_err(|e| fail(format!("{}: {e}", src.display())))?;
            write_atomic(&out.join("sweep.ron"), &text)?;
        }
    }
    let outcomes: Vec<_> = first
        .points
        .iter()
        .filter_map(|p| read_outcome(out, p))
        .collect();
    let missing: Vec<&vv_sweep::Point> = first
        .points
        .iter()
        .filter(|p| !outcomes.iter().any(|o| o.point.id == p.id))
        .collect();
    let mpath = out.join(MANIFEST);
    let locate =
        |metric: &str, msg: String| fail(format!("{}: metric `{metric}`: {msg}", mpath.display()));
    write_results(
        out,
        &Tabulate {
            title: &first.sweep_file,
            axis_names: &first.axis_names,
            metrics: &first.metrics,
            objectives: &first.objectives,
            outcomes: &outcomes,
            missing: &missing,
            search: None,
            one_axis: first.axis_names.len() == 1,
        },
        &locate,
    )?;
    let failed = outcomes.iter().filter(|o| o.exit_code != 0).count();
    println!(
        "merge        {} folder(s): {} of {} point(s) present ({copied} copied), {failed} failed, {} missing",
        dirs.len(),
        outcomes.len(),
        first.points.len(),
        missing.len()
    );
    for p in &missing {
        println!("missing      {}", p.id);
    }
    println!("wrote        {}", out.display());
    Ok(())
}
