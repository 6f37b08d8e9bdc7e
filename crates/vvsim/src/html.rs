//! `report.html` of `vvsim run` (docs/REPORTS.md): one self-contained page, readable
//! offline. Every image and plot is embedded as a `data:` URI (base64), so the file can be
//! copied or mailed alone; under each picture a relative link names the file beside it. The
//! page holds the four images side by side (cycle model, float, truth, error), the maps and
//! plots, the tables of `report.md` (rendered from the same markdown) and the resolved
//! configuration, collapsed, at the bottom. No script, no external style or font.

use crate::{fail, Fail};
use std::fmt::Write;
use std::path::Path;

/// Standard base64 (RFC 4648, with padding).
pub(crate) fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Text with `& < > "` escaped, for element content and attribute values.
pub(crate) fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            c => o.push(c),
        }
    }
    o
}

/// Inline markdown of report.md: `code` and **bold**; everything else is text.
fn inline(s: &str) -> String {
    let mut o = String::new();
    let mut code = false;
    let mut bold = false;
    let mut rest = s;
    while let Some(c) = rest.chars().next() {
        if c == '`' {
            o.push_str(if code { "</code>" } else { "<code>" });
            code = !code;
            rest = &rest[1..];
        } else if !code && rest.starts_with("**") {
            o.push_str(if bold { "</strong>" } else { "<strong>" });
            bold = !bold;
            rest = &rest[2..];
        } else {
            o.push_str(&escape(&c.to_string()));
            rest = &rest[c.len_utf8()..];
        }
    }
    if code {
        o.push_str("</code>");
    }
    if bold {
        o.push_str("</strong>");
    }
    o
}

fn cells(line: &str) -> Vec<&str> {
    let t = line.trim().trim_start_matches('|').trim_end_matches('|');
    t.split('|').map(str::trim).collect()
}

/// The subset of markdown report.md uses (headings, paragraphs, pipe tables) as HTML; `#`
/// headings become `h2`, `##` `h3` (the page has its own `h1`).
pub(crate) fn markdown_to_html(md: &str) -> String {
    let mut o = String::new();
    let lines: Vec<&str> = md.lines().collect();
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i].trim_end();
        if l.trim().is_empty() {
            i += 1;
        } else if let Some(h) = l.strip_prefix("## ") {
            let _ = writeln!(o, "<h3>{}</h3>", inline(h));
            i += 1;
        } else if let Some(h) = l.strip_prefix("# ") {
            let _ = writeln!(o, "<h2>{}</h2>", inline(h));
            i += 1;
        } else if l.starts_with('|') {
            let head = cells(l);
            i += 1;
            if i < lines.len() && lines[i].trim_start().starts_with("|-") {
                i += 1;
            }
            o.push_str("<table>\n<thead><tr>");
            for c in &head {
                let _ = write!(o, "<th>{}</th>", inline(c));
            }
            o.push_str("</tr></thead>\n<tbody>\n");
            while i < lines.len() && lines[i].trim_start().starts_with('|') {
                o.push_str("<tr>");
                for c in cells(lines[i]) {
                    let _ = write!(o, "<td>{}</td>", inline(c));
                }
                o.push_str("</tr>\n");
                i += 1;
            }
            o.push_str("</tbody>\n</table>\n");
        } else {
            let mut p = Vec::new();
            while i < lines.len() {
                let t = lines[i].trim();
                if t.is_empty() || t.starts_with('#') || t.starts_with('|') {
                    break;
                }
                p.push(inline(t));
                i += 1;
            }
            let _ = writeln!(o, "<p>{}</p>", p.join(" "));
        }
    }
    o
}

/// A picture of the page: a file of the run folder and its caption.
pub(crate) struct Picture<'a> {
    pub(crate) file: &'a str,
    pub(crate) caption: &'a str,
}

fn figure(dir: &Path, p: &Picture<'_>, o: &mut String) -> Result<(), Fail> {
    let path = dir.join(p.file);
    let data = std::fs::read(&path).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    let mime = if p.file.ends_with(".svg") {
        "image/svg+xml"
    } else {
        "image/png"
    };
    let _ = writeln!(
        o,
        "<figure><img src=\"data:{mime};base64,{}\" alt=\"{}\" />\n<figcaption>{} \
         (<a href=\"{}\">{}</a>)</figcaption></figure>",
        base64(&data),
        escape(p.caption),
        escape(p.caption),
        escape(p.file),
        escape(p.file)
    );
    Ok(())
}

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222;max-width:1800px}\
h1{font-size:1.5em}h2{font-size:1.3em}h3{font-size:1.1em;margin-top:1.5em}\
.row{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}\
figure{margin:0;border:1px solid #ddd;padding:6px;background:#fafafa}\
figure img{display:block;max-width:100%;image-rendering:pixelated}\
.images figure img{width:320px}\
figcaption{font-size:0.85em;color:#444;margin-top:4px}\
table{border-collapse:collapse;margin:0.5em 0;font-size:0.85em}\
th,td{border:1px solid #ccc;padding:2px 6px;text-align:left}th{background:#eee}\
pre{background:#f5f5f5;padding:8px;overflow:auto;font-size:0.8em}\
code{background:#f0f0f0;padding:0 2px}";

/// What the page shows.
pub(crate) struct Page<'a> {
    pub(crate) title: &'a str,
    /// The four images side by side (missing files are left out: no truth with --no-truth).
    pub(crate) images: &'a [Picture<'a>],
    /// Maps and plots, in order.
    pub(crate) plots: &'a [Picture<'a>],
    /// report.md.
    pub(crate) markdown: &'a str,
    /// config.ron.
    pub(crate) config: &'a str,
}

/// The page as HTML, the pictures read from `dir`.
pub(crate) fn render(dir: &Path, p: &Page<'_>) -> Result<String, Fail> {
    let mut o = String::new();
    let _ = write!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\" />\n\
         <title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{}</h1>\n",
        escape(p.title),
        escape(p.title)
    );
    o.push_str("<h2>Images</h2>\n<div class=\"row images\">\n");
    for pic in p.images {
        if dir.join(pic.file).exists() {
            figure(dir, pic, &mut o)?;
        }
    }
    o.push_str("</div>\n<h2>Maps and plots</h2>\n<div class=\"row\">\n");
    for pic in p.plots {
        if dir.join(pic.file).exists() {
            figure(dir, pic, &mut o)?;
        }
    }
    o.push_str("</div>\n");
    o.push_str(&markdown_to_html(p.markdown));
    let _ = write!(
        o,
        "<details>\n<summary>Resolved configuration (<a href=\"config.ron\">config.ron</a>)\
         </summary>\n<pre>{}</pre>\n</details>\n</body>\n</html>\n",
        escape(p.config)
    );
    Ok(o)
}

/// Writes `report.html` into the run folder `dir` (after every other output of the run).
/// `truth`: whether this run wrote `truth.png` (an older one is not shown).
pub(crate) fn write_report(
    dir: &Path,
    scene: &str,
    md: &str,
    config: &str,
    truth: bool,
) -> Result<(), Fail> {
    let title = format!("vvsim run: {scene}");
    let pic = |file, caption| Picture { file, caption };
    let mut images = vec![
        pic("image.png", "cycle model"),
        pic("float.png", "float golden model"),
    ];
    if truth {
        images.push(pic("truth.png", "ground truth"));
    }
    images.push(pic("error.png", "error, fixed point vs float"));
    let page = Page {
        title: &title,
        images: &images,
        plots: &[
            pic(
                "completion.png",
                "completion map: cycle of each pixel's last write",
            ),
            pic("cost.png", "cost map: node visits per pixel"),
            pic("utilization.svg", "unit occupancy"),
            pic("occupancy.svg", "link occupancy over the frame"),
            pic("throughput.svg", "pixels finished per interval"),
        ],
        markdown: md,
        config,
    };
    let html = render(dir, &page)?;
    crate::io::write_atomic(&dir.join("report.html"), &html)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_vectors() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o, "{i}");
        }
    }

    #[test]
    fn markdown_tables_headings_and_inline() {
        let h = markdown_to_html(
            "# Top\n\nScene `a<b`, **x**.\n\n| k | v |\n|---|---|\n| a | 1 |\n| b & c | 2 |\n\n## Sub\n",
        );
        assert!(h.contains("<h2>Top</h2>"), "{h}");
        assert!(
            h.contains("<p>Scene <code>a&lt;b</code>, <strong>x</strong>.</p>"),
            "{h}"
        );
        assert!(
            h.contains("<thead><tr><th>k</th><th>v</th></tr></thead>"),
            "{h}"
        );
        assert!(h.contains("<tr><td>b &amp; c</td><td>2</td></tr>"), "{h}");
        assert_eq!(h.matches("<tr>").count(), 3, "{h}");
        assert!(h.contains("<h3>Sub</h3>"), "{h}");
    }
}
