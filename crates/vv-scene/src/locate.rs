//! Finds where a field path (`objects[2].material.density`) sits in RON source text.
//!
//! RON's deserializer reports positions only for syntax and type errors; validation runs after
//! deserialisation, when spans are gone. Rather than carry spans through every type, this small
//! scanner walks the text once, tracking the key/index path at every bracket, and returns the
//! line and column where the wanted path starts. It only needs to be right on well-formed RON
//! (validation never runs on text that failed to parse).

/// One step of a field path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seg {
    Field(String),
    Index(usize),
}

/// Renders a path as `a.b[3].c`.
pub fn path_string(path: &[Seg]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Seg::Field(f) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(f);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

#[derive(Debug)]
enum Frame {
    /// `(` … `)`: a struct or tuple; `key` is the field being read.
    Paren { key: Option<String> },
    /// `[` … `]`: a list; `index` is the element being read.
    List { index: usize },
    /// `{` … `}`: a map (not used by our formats; tracked only to stay balanced).
    Map,
}

fn current_path(stack: &[Frame]) -> Vec<Seg> {
    let mut out = Vec::new();
    for f in stack {
        match f {
            Frame::Paren { key: Some(k) } => out.push(Seg::Field(k.clone())),
            Frame::Paren { key: None } => {}
            Frame::List { index } => out.push(Seg::Index(*index)),
            Frame::Map => {}
        }
    }
    out
}

/// Line and column (1-based) of every char of `chars`.
fn positions(chars: &[char]) -> Vec<(usize, usize)> {
    let mut line_of = Vec::with_capacity(chars.len());
    let (mut line, mut col) = (1usize, 1usize);
    for &c in chars {
        line_of.push((line, col));
        if c == '\n' {
            line += 1;
            col = 1;
        } else {
            col += 1;
        }
    }
    line_of
}

/// Line and column (1-based) where `path` starts in `src`, or of its longest prefix found.
pub fn locate(src: &str, path: &[Seg]) -> Option<(usize, usize)> {
    let chars: Vec<char> = src.chars().collect();
    let line_of = positions(&chars);
    let mut best: Option<(usize, (usize, usize))> = None;
    scan(&chars, chars.len(), |p, at| {
        if p.len() <= path.len() && p == &path[..p.len()] {
            let better = best.is_none_or(|(n, _)| p.len() > n);
            if better {
                best = Some((p.len(), line_of[at]));
            }
        }
    });
    best.map(|(_, pos)| pos)
}

/// The field path being read at (line, col) of `src` (1-based): the keys and list indices
/// of every open bracket before that point, with the key of the innermost struct when its
/// value has started. Used to name the field of a parser error, which RON reports by
/// position only. On text that does not parse it is a best effort.
pub fn path_at(src: &str, line: usize, col: usize) -> Vec<Seg> {
    let chars: Vec<char> = src.chars().collect();
    let line_of = positions(&chars);
    let stop = line_of
        .iter()
        .position(|&p| p >= (line, col))
        .unwrap_or(chars.len());
    let stack = scan(&chars, stop, |_, _| {});
    current_path(&stack)
}

/// Walks `chars[..stop]`, calling `consider(path, index)` where a key or list element
/// starts; returns the bracket stack at `stop`.
fn scan(chars: &[char], stop: usize, mut consider: impl FnMut(&[Seg], usize)) -> Vec<Frame> {
    let mut stack: Vec<Frame> = Vec::new();
    let mut i = 0;
    let n = stop.min(chars.len());
    // Position of the first significant char of the current list element, if not yet seen.
    let mut pending_elem = false;
    while i < n {
        let c = chars[i];
        if c == '/' && i + 1 < n && chars[i + 1] == '/' {
            while i < n && chars[i] != '\n' {
                i += 1;
            }
            continue;
        }
        if c == '/' && i + 1 < n && chars[i + 1] == '*' {
            i += 2;
            while i + 1 < n && !(chars[i] == '*' && chars[i + 1] == '/') {
                i += 1;
            }
            i += 2;
            continue;
        }
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        if pending_elem {
            pending_elem = false;
            if c != ']' {
                consider(&current_path(&stack), i);
            }
        }
        match c {
            '"' => {
                i += 1;
                while i < n && chars[i] != '"' {
                    if chars[i] == '\\' {
                        i += 1;
                    }
                    i += 1;
                }
                i += 1;
            }
            '(' => {
                stack.push(Frame::Paren { key: None });
                i += 1;
            }
            '[' => {
                stack.push(Frame::List { index: 0 });
                pending_elem = true;
                i += 1;
            }
            '{' => {
                stack.push(Frame::Map);
                i += 1;
            }
            ')' | ']' | '}' => {
                stack.pop();
                i += 1;
            }
            ',' => {
                match stack.last_mut() {
                    Some(Frame::Paren { key }) => *key = None,
                    Some(Frame::List { index }) => {
                        *index += 1;
                        pending_elem = true;
                    }
                    _ => {}
                }
                i += 1;
            }
            c if c.is_alphabetic() || c == '_' => {
                let start = i;
                while i < n && (chars[i].is_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                let word: String = chars[start..i].iter().collect();
                let mut j = i;
                while j < n && chars[j].is_whitespace() {
                    j += 1;
                }
                let is_key = j < n && chars[j] == ':' && !(j + 1 < n && chars[j + 1] == ':');
                if is_key {
                    if let Some(Frame::Paren { key }) = stack.last_mut() {
                        *key = Some(word);
                        consider(&current_path(&stack), start);
                    }
                    i = j + 1;
                }
            }
            _ => i += 1,
        }
    }
    stack
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_nested_fields_and_list_elements() {
        let src = "(\n  camera: (near: 1.0, far: 2.0),\n  objects: [\n    (name: \"a\", x: 1),\n    (name: \"b\",\n     material: Opaque(color: [1, 0, 0])),\n  ],\n)";
        let p = vec![Seg::Field("camera".into()), Seg::Field("far".into())];
        assert_eq!(locate(src, &p), Some((2, 23)));
        let p = vec![
            Seg::Field("objects".into()),
            Seg::Index(1),
            Seg::Field("material".into()),
            Seg::Field("color".into()),
        ];
        assert_eq!(locate(src, &p), Some((6, 23)));
        let p = vec![Seg::Field("objects".into()), Seg::Index(1)];
        assert_eq!(locate(src, &p), Some((5, 5)));
        // A missing leaf falls back to its longest existing prefix.
        let p = vec![Seg::Field("camera".into()), Seg::Field("fov_deg".into())];
        assert_eq!(locate(src, &p), Some((2, 3)));
    }

    #[test]
    fn ignores_comments_and_strings() {
        let src = "( // near: here\n  name: \"near: no\", near: 3 )";
        let p = vec![Seg::Field("near".into())];
        assert_eq!(locate(src, &p), Some((2, 21)));
    }
}
