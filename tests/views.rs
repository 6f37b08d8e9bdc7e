//! The maps, plots and page of `vvsim run` (docs/REPORTS.md) and the Perfetto flow arrows
//! (docs/TRACES.md), tested as a user sees them: the files are there, report.html is
//! well-formed and every picture or link in it resolves (embedded data or a file beside it),
//! the flows connect slices that exist, the completion map agrees with the image.

mod support;
use support::*;

use std::collections::BTreeMap;
use std::path::Path;
use vv_fixed::DatapathRegistry;
use vv_pipeline::functional::Setup;
use vv_pipeline::ArchConfig;

/// An element of a parsed page: its name and attributes.
#[derive(Debug)]
struct Element {
    name: String,
    attrs: BTreeMap<String, String>,
}

const VOID: [&str; 14] = [
    "area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track",
    "wbr", "param",
];

/// A strict checker of the HTML this project writes: every element closed in order (void
/// elements excepted), attributes double-quoted without `<` or `"`, no raw `<` or stray `&` in
/// text, one `html` root holding `head` and `body`. Returns the elements in document order.
fn parse_html(s: &str) -> Result<Vec<Element>, String> {
    let mut out = Vec::new();
    let mut stack: Vec<String> = Vec::new();
    let b = s.as_bytes();
    let mut i = 0;
    let at = |i: usize| format!("byte {i}");
    let check_text = |t: &str, i: usize| -> Result<(), String> {
        let mut rest = t;
        while let Some(k) = rest.find('&') {
            let e = &rest[k + 1..];
            let end = e.find(';').ok_or(format!("stray & at {}", at(i)))?;
            let name = &e[..end];
            let ok = matches!(name, "amp" | "lt" | "gt" | "quot" | "apos")
                || (name.starts_with('#') && name[1..].chars().all(|c| c.is_ascii_digit()));
            if !ok {
                return Err(format!("unknown entity &{name}; at {}", at(i)));
            }
            rest = &e[end + 1..];
        }
        if t.contains('>') {
            return Err(format!("raw > in text at {}", at(i)));
        }
        Ok(())
    };
    if !s.starts_with("<!DOCTYPE html>") {
        return Err("no <!DOCTYPE html>".into());
    }
    i += "<!DOCTYPE html>".len();
    while i < b.len() {
        if b[i] != b'<' {
            let j = s[i..].find('<').map_or(b.len(), |k| i + k);
            check_text(&s[i..j], i)?;
            i = j;
            continue;
        }
        if s[i..].starts_with("<!--") {
            i += s[i..].find("-->").ok_or("unclosed comment")? + 3;
            continue;
        }
        let close = s[i..]
            .find('>')
            .ok_or(format!("unclosed tag at {}", at(i)))?
            + i;
        let inner = &s[i + 1..close];
        if inner.contains('<') {
            return Err(format!("< inside a tag at {}", at(i)));
        }
        if let Some(name) = inner.strip_prefix('/') {
            let top = stack.pop().ok_or(format!("</{name}> with nothing open"))?;
            if top != name {
                return Err(format!("</{name}> closes <{top}> at {}", at(i)));
            }
            i = close + 1;
            continue;
        }
        let self_closing = inner.ends_with('/');
        let inner = inner.trim_end_matches('/').trim_end();
        let name_end = inner.find(char::is_whitespace).unwrap_or(inner.len());
        let name = inner[..name_end].to_string();
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(format!("bad tag name `{name}` at {}", at(i)));
        }
        let mut attrs = BTreeMap::new();
        let mut rest = inner[name_end..].trim_start();
        while !rest.is_empty() {
            let eq = rest
                .find("=\"")
                .ok_or(format!("unquoted attribute at {}", at(i)))?;
            let key = rest[..eq].to_string();
            if !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '-') {
                return Err(format!("bad attribute `{key}` at {}", at(i)));
            }
            let v = &rest[eq + 2..];
            let end = v
                .find('"')
                .ok_or(format!("unclosed attribute at {}", at(i)))?;
            check_text(&v[..end], i)?;
            if attrs.insert(key.clone(), v[..end].to_string()).is_some() {
                return Err(format!("attribute {key} twice at {}", at(i)));
            }
            rest = v[end + 1..].trim_start();
        }
        let void = VOID.contains(&name.as_str());
        if self_closing && !void {
            return Err(format!("<{name} /> is not a void element"));
        }
        if stack.is_empty() && name != "html" {
            return Err(format!("<{name}> outside <html>"));
        }
        if stack.is_empty() && out.iter().any(|e: &Element| e.name == "html") {
            return Err("a second <html>".into());
        }
        i = close + 1;
        if name == "style" || name == "script" {
            let end = format!("</{name}>");
            let k = s[i..].find(&end).ok_or(format!("unclosed <{name}>"))?;
            i += k + end.len();
        } else if !void {
            stack.push(name.clone());
        }
        out.push(Element { name, attrs });
    }
    if !stack.is_empty() {
        return Err(format!("unclosed: {stack:?}"));
    }
    let names: Vec<&str> = out.iter().map(|e| e.name.as_str()).collect();
    for n in ["html", "head", "title", "body"] {
        if !names.contains(&n) {
            return Err(format!("no <{n}>"));
        }
    }
    Ok(out)
}

/// Standard base64 decoding (with padding).
fn unbase64(s: &str) -> Result<Vec<u8>, String> {
    let val = |c: u8| -> Result<u32, String> {
        Ok(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return Err(format!("bad base64 byte {c}")),
        } as u32)
    };
    let b = s.as_bytes();
    if !b.len().is_multiple_of(4) {
        return Err("base64 length".into());
    }
    let mut out = Vec::new();
    for q in b.chunks(4) {
        let pad = q.iter().rev().take_while(|&&c| c == b'=').count();
        let mut n = 0u32;
        for &c in &q[..4 - pad] {
            n = (n << 6) | val(c)?;
        }
        n <<= 6 * pad as u32;
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    Ok(out)
}

/// Every `src` and `href` of the page resolves: a `data:` URI decodes to a PNG or an SVG
/// that is byte for byte a file of the folder, a relative path names a file that exists.
/// Returns the files the page shows or links, by name.
fn check_references(dir: &Path, elements: &[Element]) -> Vec<String> {
    let files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    let mut seen = Vec::new();
    for e in elements {
        for key in ["src", "href"] {
            let Some(v) = e.attrs.get(key) else { continue };
            if let Some(d) = v.strip_prefix("data:") {
                let (mime, b64) = d.split_once(";base64,").expect("base64 data URI");
                let data = unbase64(b64).unwrap();
                match mime {
                    "image/png" => assert!(data.starts_with(b"\x89PNG\r\n\x1a\n"), "{mime}"),
                    "image/svg+xml" => {
                        let t = String::from_utf8(data.clone()).unwrap();
                        assert!(t.contains("<svg") && t.trim_end().ends_with("</svg>"));
                    }
                    m => panic!("unexpected embedded type {m}"),
                }
                let f = files
                    .iter()
                    .find(|(_, b)| *b == data)
                    .unwrap_or_else(|| panic!("embedded {mime} is no file of {}", dir.display()));
                seen.push(f.0.clone());
            } else {
                assert!(!v.contains("://") && !v.starts_with('/'), "external: {v}");
                assert!(dir.join(v).is_file(), "{v} is referenced but missing");
                seen.push(v.clone());
            }
        }
    }
    seen
}

/// Thread names of a trace, by (pid, tid).
fn thread_names(events: &[serde_json::Value]) -> BTreeMap<(u64, u64), String> {
    events
        .iter()
        .filter(|e| e["ph"] == "M" && e["name"] == "thread_name")
        .map(|e| {
            (
                (e["pid"].as_u64().unwrap(), e["tid"].as_u64().unwrap()),
                e["args"]["name"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Every flow of a trace: one `s` first, one `f` last, `t` between, in time order, each
/// point inside a `busy` or `stalled` slice of its track; the first point on a subdivision
/// track, the last on an accumulator's. Returns the number of flows.
fn check_flows(json: &serde_json::Value) -> usize {
    let events = json["traceEvents"].as_array().unwrap();
    let names = thread_names(events);
    let mut slices: BTreeMap<(u64, u64), Vec<(u64, u64)>> = BTreeMap::new();
    for e in events.iter().filter(|e| e["ph"] == "X") {
        let k = (e["pid"].as_u64().unwrap(), e["tid"].as_u64().unwrap());
        let ts = e["ts"].as_u64().unwrap();
        slices
            .entry(k)
            .or_default()
            .push((ts, ts + e["dur"].as_u64().unwrap()));
    }
    let mut flows: BTreeMap<u64, Vec<&serde_json::Value>> = BTreeMap::new();
    for e in events
        .iter()
        .filter(|e| ["s", "t", "f"].contains(&e["ph"].as_str().unwrap_or("")))
    {
        flows.entry(e["id"].as_u64().unwrap()).or_default().push(e);
    }
    for (id, pts) in &flows {
        assert!(pts.len() >= 2, "flow {id}");
        assert_eq!(pts[0]["ph"], "s", "flow {id}");
        assert_eq!(pts[pts.len() - 1]["ph"], "f", "flow {id}");
        assert!(pts[1..pts.len() - 1].iter().all(|p| p["ph"] == "t"));
        let mut last = 0;
        for p in pts {
            let k = (p["pid"].as_u64().unwrap(), p["tid"].as_u64().unwrap());
            let ts = p["ts"].as_u64().unwrap();
            assert!(ts >= last, "flow {id} goes back in time");
            last = ts;
            assert_eq!(p["bp"], "e");
            let inside = slices
                .get(&k)
                .is_some_and(|v| v.iter().any(|&(a, b)| a <= ts && ts < b));
            assert!(inside, "flow {id}: no slice on {k:?} at {ts}");
        }
        let track = |p: &serde_json::Value| {
            names[&(p["pid"].as_u64().unwrap(), p["tid"].as_u64().unwrap())].clone()
        };
        assert_eq!(track(pts[0]), "subdivision", "flow {id}");
        assert_eq!(track(pts[pts.len() - 1]), "accumulator", "flow {id}");
    }
    flows.len()
}

#[test]
fn run_writes_the_maps_plots_and_a_well_formed_self_contained_page() {
    let d = tmpdir("views");
    let out = d.join("out");
    let json = d.join("run.json");
    let o = vvsim(&[
        "run",
        "--width",
        "24",
        "--height",
        "24",
        "--sample-every",
        "100",
        "--perfetto",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "completion.png",
        "cost.png",
        "error.png",
        "utilization.svg",
        "occupancy.svg",
        "throughput.svg",
        "report.html",
        "truth.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Plots name what they show; every unit has its bar, every link its line.
    let util = std::fs::read_to_string(out.join("utilization.svg")).unwrap();
    for u in [
        "setup",
        "p0.subdivision",
        "p0.accumulator",
        "memory",
        "stalled",
    ] {
        assert!(util.contains(u), "utilization.svg lacks {u}");
    }
    let occ = std::fs::read_to_string(out.join("occupancy.svg")).unwrap();
    assert!(occ.contains("p0.subdivision-&gt;texture") || occ.contains("p0.subdivision->texture"));
    assert!(
        occ.contains("sampled every 100 cycles"),
        "the interval is stated"
    );
    assert!(std::fs::read_to_string(out.join("throughput.svg"))
        .unwrap()
        .contains("Pixels finished per"));
    // The maps have grown a colour bar: wider than the frame.
    for f in ["cost.png", "error.png", "completion.png"] {
        let (w, _) = image::image_dimensions(out.join(f)).unwrap();
        assert!(w > 24 * 8, "{f} is {w} wide");
    }

    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let elements = parse_html(&html).unwrap_or_else(|e| panic!("report.html: {e}"));
    let seen = check_references(&out, &elements);
    for f in [
        "image.png",
        "float.png",
        "truth.png",
        "error.png",
        "completion.png",
        "cost.png",
        "utilization.svg",
        "occupancy.svg",
        "throughput.svg",
        "config.ron",
    ] {
        assert!(seen.iter().any(|s| s == f), "report.html does not show {f}");
    }
    // Embedded, not linked: the page alone carries every picture.
    let imgs: Vec<&Element> = elements.iter().filter(|e| e.name == "img").collect();
    assert_eq!(imgs.len(), 9);
    assert!(imgs.iter().all(|e| e.attrs["src"].starts_with("data:")));
    // The four images come first, in order, side by side.
    let alts: Vec<&str> = imgs[..4].iter().map(|e| e.attrs["alt"].as_str()).collect();
    assert_eq!(
        alts,
        [
            "cycle model",
            "float golden model",
            "ground truth",
            "error, fixed point vs float"
        ]
    );
    // Every table of report.md, and the configuration collapsed at the bottom.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let md_tables = md
        .split("\n\n")
        .filter(|b| b.trim_start().starts_with('|'))
        .count();
    let tables = elements.iter().filter(|e| e.name == "table").count();
    assert_eq!(tables, md_tables);
    assert!(md_tables >= 5);
    let cycles: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let n = cycles["cycles"].as_u64().unwrap().to_string();
    assert!(html.contains(&format!("<td>{n}</td>")), "cycle count table");
    let last = elements.iter().rposition(|e| e.name == "details").unwrap();
    assert!(elements[last + 1..]
        .iter()
        .all(|e| e.name == "summary" || e.name == "a" || e.name == "pre"));
    let cfg = std::fs::read_to_string(out.join("config.ron")).unwrap();
    let first_line = cfg.lines().nth(1).unwrap().trim();
    assert!(html.contains(&first_line.replace('"', "&quot;")));

    // The run's Perfetto file has flow arrows that connect slices of the leaf's units.
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(check_flows(&v) >= 1, "no flow in the run's trace");

    headless_render(&out.join("report.html"), &d);
    let _ = std::fs::remove_dir_all(&d);
}

/// Renders the page in a headless browser when one is installed, and checks the screenshot
/// is not blank; skipped (with a note) otherwise.
fn headless_render(page: &Path, tmp: &Path) {
    let browsers = [
        "chromium",
        "chromium-browser",
        "google-chrome",
        "google-chrome-stable",
    ];
    let found = browsers.iter().find(|b| {
        std::process::Command::new(b)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let Some(b) = found else {
        eprintln!("no headless browser on this machine: report.html not rendered");
        return;
    };
    let shot = tmp.join("shot.png");
    let o = std::process::Command::new(b)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--window-size=1280,1600",
            &format!("--screenshot={}", shot.display()),
            &format!("file://{}", page.canonicalize().unwrap().display()),
        ])
        .output()
        .unwrap();
    assert!(
        shot.is_file(),
        "{b}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let img = image::open(&shot).unwrap().to_rgb8();
    let first = img.get_pixel(0, 0).0;
    let differing = img.pixels().filter(|p| p.0 != first).count();
    assert!(
        differing > (img.width() * img.height() / 50) as usize,
        "the screenshot is blank"
    );
}

#[test]
fn flows_connect_existing_slices_and_the_completion_map_matches_the_image() {
    let a = ArchConfig::load(&root().join("configs/arch/baseline.ron")).unwrap();
    // The sphere: every pixel it covers gets a hit; nothing reaches the background.
    for name in ["figure4", "sphere"] {
        let s = scene(name, 32);
        let mut reg = DatapathRegistry::new();
        let setup = Setup::new(&s, &a, &mut reg).unwrap();
        let key = |m: &vv_cycle::msg::Msg| match m {
            vv_cycle::msg::Msg::Work(w) => Some(w.leaf.pixel() as u64 * 1_000_003 + 7),
            _ => None,
        };
        let mut perf = vv_trace::perfetto::PerfettoWriter::new(
            Vec::new(),
            vv_trace::Window::ALL,
            u64::MAX,
            500.0,
            "t",
        )
        .with_flows(key, 3);
        let run = vv_cycle::run_with(&setup, &mut [&mut perf]).unwrap();
        let plain = vv_cycle::run(&setup).unwrap();
        assert_eq!((plain.cycles, &plain.image), (run.cycles, &run.image));
        assert_eq!(
            plain.completion, run.completion,
            "the flows changed nothing"
        );
        let json: serde_json::Value =
            serde_json::from_slice(&perf.finish().unwrap().0.unwrap()).unwrap();
        let n = check_flows(&json);
        assert!(n >= 10, "{name}: {n} flows");
        // Completion: within the frame, and written where the image is not background.
        assert!(run.completion.iter().all(|&c| c < run.cycles), "{name}");
        let bg = plain.image.rgb[0];
        if name == "sphere" {
            let mut covered = 0;
            for (k, px) in run.image.rgb.iter().enumerate() {
                if *px != bg {
                    covered += 1;
                    assert!(run.completion[k] > 0, "{name}: pixel {k} has no completion");
                } else {
                    assert_eq!(run.completion[k], 0, "{name}: background pixel {k} written");
                }
            }
            assert!(covered > 100, "{covered}");
        }
        // A later item can only make the map later: the accumulator's pipeline latency
        // is a lower bound of every write.
        let lat = u64::from(a.cycle.units.accumulator.latency);
        assert!(run
            .completion
            .iter()
            .filter(|&&c| c > 0)
            .all(|&c| c >= lat - 1));
    }
}
