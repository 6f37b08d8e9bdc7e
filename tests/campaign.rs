//! The bad-input campaign (issue 12): every row of `tests/campaign/cases.txt` is one case, a
//! command line on a scene and an architecture made from `tests/campaign/base.ron` and
//! `configs/arch/baseline.ron` by a few edits, with the exit code and the message it must
//! give. Each case runs the program as a child process under a time limit (killed past it)
//! and a memory limit (`ulimit -v`), so the campaign can neither hang nor take the machine
//! down. Besides each row's own expectation, every case must: not panic, not time out,
//! print at most two lines on stderr for an error (one, or one and the usage hint), and no
//! line longer than 2 100 characters. The totals (cases by class and exit code, located
//! messages, memory refusals) are printed and recorded in docs/RELIABILITY.md.
//!
//! Row format: `class | args | exit | pattern | edits`, fields split at ` | ` (the first
//! four; the edits may contain `|`). In args, pattern and edits: `{S}` the scene file,
//! `{A}` the architecture file, `{O}` a fresh output folder, `{T}` the case's folder, `{L4}`,
//! `{L8}`, `{L3}` PNG layers of 4×4, 8×8 and 3×3 pixels, `{R}` the repository. In the pattern, `*` stands for one
//! or more digits; it must occur in stderr (and stdout, for exit 0). Edits, split at ` ;; `:
//! `s:OLD=>NEW` (the scene's first OLD), `sa:OLD=>NEW` (every one), `a:OLD=>NEW` (the
//! architecture), `S:TEXT` / `A:TEXT` (whole text, `\n` for a newline), `Sbytes:HEX`,
//! `Sfile:PATH` / `Afile:PATH` (the file given instead), `Aat:PATH` (the architecture
//! written there), `mkdir:NAME` (a folder in the case's folder), `bom` / `abom` (a byte-order mark),
//! `crlf`, `+s:TEXT` (appended), `nest:N` (N open brackets), `long:N` (a one-line file of
//! N bytes), `objects:N` (N spheres), `perts:N` (N perturbations on the first object),
//! `unused:N` (N unused 256³ noise textures).

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use support::{root, tmpdir, try_output_within};

/// Time limit of one case, seconds (the slowest takes well under one on 2 cores).
const CASE_TIMEOUT_S: u64 = 60;
/// Address-space limit of one case (`ulimit -v`), KiB: 4 GiB, so the program's default
/// memory budget is 3 GiB and a run estimated above it is refused.
const CASE_MEMORY_KIB: u64 = 4 << 20;

struct Case {
    line: usize,
    class: String,
    args: String,
    exit: i32,
    pattern: String,
    edits: String,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(root().join("tests/campaign/cases.txt")).unwrap();
    let mut v = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.splitn(5, " | ").collect();
        assert!(
            f.len() >= 4,
            "cases.txt:{}: needs 4 or 5 fields: {l}",
            i + 1
        );
        v.push(Case {
            line: i + 1,
            class: f[0].trim().to_string(),
            args: f[1].trim().to_string(),
            exit: f[2]
                .trim()
                .parse()
                .unwrap_or_else(|_| panic!("cases.txt:{}: exit", i + 1)),
            pattern: f[3].trim().trim_end_matches('|').trim().to_string(),
            edits: f.get(4).map_or("", |s| s.trim()).to_string(),
        });
    }
    v
}

/// `*` matches one or more digits; everything else literally.
fn matches(hay: &str, pat: &str) -> bool {
    fn at(h: &[u8], p: &[u8]) -> bool {
        match p.split_first() {
            None => true,
            Some((b'*', rest)) => {
                let n = h.iter().take_while(|c| c.is_ascii_digit()).count();
                (1..=n).rev().any(|k| at(&h[k..], rest))
            }
            Some((c, rest)) => h.first() == Some(c) && at(&h[1..], rest),
        }
    }
    let (h, p) = (hay.as_bytes(), pat.as_bytes());
    (0..=h.len()).any(|i| at(&h[i..], p))
}

/// Whether a message names a file position `file:LINE:COL:`.
fn located(s: &str) -> bool {
    s.lines().any(|l| {
        l.split(':').collect::<Vec<_>>().windows(2).any(|w| {
            !w[0].is_empty()
                && !w[1].is_empty()
                && w.iter().all(|x| x.chars().all(|c| c.is_ascii_digit()))
        })
    })
}

fn write_png(p: &Path, w: u32, h: u32) {
    let img = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([(x * 40) as u8, (y * 40) as u8, 128])
    });
    img.save(p).unwrap();
}

struct Prepared {
    dir: PathBuf,
    scene: PathBuf,
    arch: PathBuf,
}

fn unescape(s: &str) -> String {
    s.replace("\\n", "\n")
}

fn prepare(c: &Case, idx: usize, top: &Path) -> Prepared {
    let dir = top.join(format!("c{idx:03}"));
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(root().join("tests/campaign/base.ron")).unwrap();
    let arch0 = std::fs::read_to_string(root().join("configs/arch/baseline.ron")).unwrap();
    let (mut scene, mut arch): (Vec<u8>, Vec<u8>) = (base.into_bytes(), arch0.into_bytes());
    let mut scene_path = dir.join("scene.ron");
    let mut arch_path = dir.join("arch.ron");
    let mut write_arch_at = false;
    let sub = |s: &str| {
        s.replace("{T}", dir.to_str().unwrap())
            .replace("{R}", root().to_str().unwrap())
            .replace("{L4}", top.join("l4.png").to_str().unwrap())
            .replace("{L8}", top.join("l8.png").to_str().unwrap())
            .replace("{L3}", top.join("l3.png").to_str().unwrap())
    };
    let replace = |t: &mut Vec<u8>, spec: &str, all: bool| {
        let (old, new) = spec
            .split_once("=>")
            .unwrap_or_else(|| panic!("cases.txt:{}: `=>`", c.line));
        let (old, new) = (unescape(&sub(old)), unescape(&sub(new)));
        let s = String::from_utf8(t.clone()).unwrap();
        assert!(
            s.contains(&old),
            "cases.txt:{}: `{old}` not in the text",
            c.line
        );
        *t = if all {
            s.replace(&old, &new)
        } else {
            s.replacen(&old, &new, 1)
        }
        .into_bytes();
    };
    for e in c
        .edits
        .split(" ;; ")
        .map(str::trim)
        .filter(|e| !e.is_empty())
    {
        let (op, arg) = e.split_once(':').unwrap_or((e, ""));
        match op {
            "s" => replace(&mut scene, arg, false),
            "sa" => replace(&mut scene, arg, true),
            "a" => replace(&mut arch, arg, false),
            "S" => scene = unescape(&sub(arg)).into_bytes(),
            "A" => arch = unescape(&sub(arg)).into_bytes(),
            "+s" => scene.extend(unescape(arg).bytes()),
            "Sbytes" => {
                scene = (0..arg.len() / 2)
                    .map(|i| u8::from_str_radix(&arg[2 * i..2 * i + 2], 16).unwrap())
                    .collect()
            }
            "Sfile" => scene_path = PathBuf::from(sub(arg)),
            "Afile" => arch_path = PathBuf::from(sub(arg)),
            "Aat" => {
                arch_path = PathBuf::from(sub(arg));
                write_arch_at = true;
            }
            "mkdir" => std::fs::create_dir_all(dir.join(arg)).unwrap(),
            "bom" => scene.splice(0..0, [0xef, 0xbb, 0xbf]).for_each(drop),
            "abom" => arch.splice(0..0, [0xef, 0xbb, 0xbf]).for_each(drop),
            "crlf" => {
                scene = String::from_utf8(scene)
                    .unwrap()
                    .replace('\n', "\r\n")
                    .into_bytes()
            }
            "nest" => {
                let n: usize = arg.parse().unwrap();
                scene = std::iter::repeat_n(b'[', n).collect();
            }
            "long" => {
                let n: usize = arg.parse().unwrap();
                let mut v = b"(camera: ".to_vec();
                v.resize(n, b'x');
                scene = v;
            }
            "objects" | "perts" | "unused" => {
                let n: usize = arg.parse().unwrap();
                let s = String::from_utf8(scene).unwrap();
                let s = match op {
                    "objects" => {
                        let objs: String = (0..n)
                            .map(|i| {
                                format!(
                                    "(name: \"o{i}\", shape: Sphere(radius: 0.05), transform: (translate: [{}, {}, 0.0]), material: Opaque(color: [0.5, 0.5, 0.5])),\n",
                                    (i % 8) as f64 * 0.2 - 0.7,
                                    (i / 8) as f64 * 0.2 - 0.7
                                )
                            })
                            .collect();
                        let at = s.find("objects: [").unwrap() + "objects: [".len();
                        let end = s.rfind("],").unwrap();
                        format!("{}\n{objs}{}", &s[..at], &s[end..])
                    }
                    "perts" => {
                        let p: String = (0..n)
                            .map(|i| format!("(shape: Sphere(radius: 0.2), transform: (translate: [{}, 0.3, 0.0]), amplitude: 0.5),", i as f64 * 0.05))
                            .collect();
                        s.replacen(
                            "material: Opaque(",
                            &format!("perturbations: [{p}],\n            material: Opaque("),
                            1,
                        )
                    }
                    _ => {
                        let t: String = (0..n)
                            .map(|i| format!("(name: \"u{i}\", source: Noise(seed: {i}, size: [256, 256, 256])),\n"))
                            .collect();
                        s.replacen("textures: [", &format!("textures: [\n{t}"), 1)
                    }
                };
                scene = s.into_bytes();
            }
            _ => panic!("cases.txt:{}: unknown edit `{op}`", c.line),
        }
    }
    if scene_path == dir.join("scene.ron") {
        std::fs::write(&scene_path, &scene).unwrap();
    }
    if arch_path == dir.join("arch.ron") || write_arch_at {
        std::fs::write(&arch_path, &arch).unwrap();
    }
    Prepared {
        dir,
        scene: scene_path,
        arch: arch_path,
    }
}

struct Outcome {
    code: Option<i32>,
    stderr: String,
    stdout: String,
    timed_out: bool,
}

fn run_case(c: &Case, p: &Prepared, top: &Path) -> Outcome {
    let out = p.dir.join("out");
    let sub = |s: &str| {
        s.replace("{S}", p.scene.to_str().unwrap())
            .replace("{A}", p.arch.to_str().unwrap())
            .replace("{O}", out.to_str().unwrap())
            .replace("{T}", p.dir.to_str().unwrap())
            .replace("{L4}", top.join("l4.png").to_str().unwrap())
            .replace("{L8}", top.join("l8.png").to_str().unwrap())
            .replace("{L3}", top.join("l3.png").to_str().unwrap())
    };
    let args: Vec<String> = c.args.split_whitespace().map(sub).collect();
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg(format!("ulimit -v {CASE_MEMORY_KIB} && exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_vvsim"))
        .args(&args)
        .current_dir(&p.dir);
    match try_output_within(&mut cmd, Duration::from_secs(CASE_TIMEOUT_S)) {
        Some(o) => Outcome {
            code: o.status.code(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            timed_out: false,
        },
        None => Outcome {
            code: None,
            stderr: String::new(),
            stdout: String::new(),
            timed_out: true,
        },
    }
}

#[cfg(unix)]
#[test]
fn campaign() {
    support::arm_deadline();
    let cases = cases();
    let top = tmpdir("campaign");
    write_png(&top.join("l4.png"), 4, 4);
    write_png(&top.join("l8.png"), 8, 8);
    write_png(&top.join("l3.png"), 3, 3);
    let prepared: Vec<Prepared> = cases
        .iter()
        .enumerate()
        .map(|(i, c)| prepare(c, i, &top))
        .collect();
    // Two cases at a time (the machine has 2 cores).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Outcome>>> =
        cases.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= cases.len() {
                    break;
                }
                let o = run_case(&cases[i], &prepared[i], &top);
                *results[i].lock().unwrap() = Some(o);
            });
        }
    });
    let mut failures = Vec::new();
    let mut by_class: BTreeMap<&str, usize> = BTreeMap::new();
    let mut by_code: BTreeMap<String, usize> = BTreeMap::new();
    let (mut located_n, mut errors, mut panics, mut hangs, mut refusals) = (0, 0, 0, 0, 0);
    for (i, c) in cases.iter().enumerate() {
        let o = results[i].lock().unwrap().take().unwrap();
        let p = &prepared[i];
        *by_class.entry(&c.class).or_default() += 1;
        *by_code
            .entry(o.code.map_or("killed".into(), |k| k.to_string()))
            .or_default() += 1;
        let what = format!("cases.txt:{} [{}] vvsim {}", c.line, c.class, c.args);
        if o.timed_out {
            hangs += 1;
            failures.push(format!("{what}: timed out after {CASE_TIMEOUT_S} s"));
            continue;
        }
        if o.stderr.contains("panicked") || o.code == Some(101) {
            panics += 1;
            failures.push(format!("{what}: panicked: {}", o.stderr));
        }
        if o.code != Some(c.exit) {
            failures.push(format!(
                "{what}: exit {:?}, expected {}: {}{}",
                o.code,
                c.exit,
                o.stderr,
                o.stdout.lines().next().unwrap_or("")
            ));
            continue;
        }
        let pat = c
            .pattern
            .replace("{S}", p.scene.to_str().unwrap())
            .replace("{A}", p.arch.to_str().unwrap())
            .replace("{T}", p.dir.to_str().unwrap());
        let hay = format!("{}{}", o.stderr, o.stdout);
        if !pat.is_empty() && !matches(&hay, &pat) {
            failures.push(format!("{what}: `{pat}` not in: {hay}"));
        }
        if o.code != Some(0) {
            errors += 1;
            let lines: Vec<&str> = o.stderr.lines().collect();
            let one_line = lines.len() == 1
                || (lines.len() == 2 && lines[1].starts_with("For more information"));
            if !one_line {
                failures.push(format!("{what}: not one line: {}", o.stderr));
            }
            if lines.iter().any(|l| l.chars().count() > 2100) {
                failures.push(format!("{what}: an error line of {} bytes", o.stderr.len()));
            }
            if located(&o.stderr) {
                located_n += 1;
            }
            if o.stderr.contains("would need about") {
                refusals += 1;
            }
        }
    }
    eprintln!("campaign: {} cases", cases.len());
    for (k, n) in &by_class {
        eprintln!("  class {k:<16} {n}");
    }
    for (k, n) in &by_code {
        eprintln!("  exit {k:<6} {n}");
    }
    eprintln!(
        "  errors {errors}, located (file:line:col) {located_n}, memory refusals {refusals}, panics {panics}, hangs {hangs}"
    );
    let _ = std::fs::remove_dir_all(&top);
    assert!(cases.len() >= 150, "the campaign has {} cases", cases.len());
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

#[test]
fn the_pattern_matcher_works() {
    assert!(matches("a.ron:12:5: field", "a.ron:*:*: field"));
    assert!(!matches("a.ron:x:5: field", "a.ron:*:*: field"));
    assert!(matches("anything", ""));
    assert!(located("error: f.ron:3:4: bad"));
    assert!(!located("error: no position here"));
}
