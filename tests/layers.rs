//! The layer check: `src/` is cut into layers (see the table in `src/lib.rs`), each importing only
//! from the layers below it, with no import cycle between folders or loose files.
//!
//! Reads every `src/**/*.rs` but the crate roots (`lib.rs`, `main.rs`, `src/bin/`), drops comments,
//! string contents and `#[cfg(test)]` items (tests may import anything), resolves each `crate::…`
//! and `super::…` path to the folder or loose file it names (depth 1; depth 2 inside `physics/`)
//! and fails on a path to a higher layer (or to a higher rank inside one), on a path that names
//! no layer (an old top-level name that only the crate root re-exports) and on any cycle in the
//! graph of these imports.
//! `cargo test --release --test layers -- --nocapture` prints the graph.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The parts of the tree, bottom to top: (part, layer, rank in the layer). A part may import
/// the parts of lower layers and those of its own layer with a rank no higher than its own
/// (parts of one rank as long as no cycle forms).
const LAYERS: &[(&str, usize, usize)] = &[
    ("error", 1, 0),
    ("memory", 1, 1),
    ("linalg", 2, 0),
    ("model", 3, 0),
    ("physics", 4, 0),
    ("physics::rod", 4, 1),
    ("physics::frenet", 4, 1),
    ("physics::forces", 4, 1),
    ("physics::super_helix", 4, 2),
    ("physics::hair", 4, 3),
    ("physics::models", 4, 4),
    ("time", 5, 0),
    ("analysis", 6, 0),
    ("io", 7, 0),
    ("experiments", 8, 0),
];

/// Names the crate root re-exports from a layer (`crate::Model`, `crate::Result`, …).
const ROOT_NAMES: &[(&str, &str)] = &[("Model", "model"), ("Result", "error"), ("PbmError", "error")];

fn layer_of(node: &str) -> Option<(usize, usize)> {
    LAYERS.iter().find(|(n, _, _)| *n == node).map(|&(_, l, r)| (l, r))
}

/// `src/physics/hair/guide.rs` → `["physics", "hair", "guide"]`; a `mod.rs` is its folder.
fn module_path(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
    let last = parts.pop().unwrap();
    let stem = last.strip_suffix(".rs").unwrap_or(&last).to_string();
    if stem != "mod" {
        parts.push(stem);
    }
    parts
}

/// The part (node) a module path belongs to: its first segment, or its first two inside
/// `physics` (the folder's own `mod.rs` is the node `physics`).
fn node_of(module: &[String]) -> String {
    match module {
        [] => String::new(),
        [p, rest @ ..] if p == "physics" && !rest.is_empty() => format!("physics::{}", rest[0]),
        [p, ..] => p.clone(),
    }
}

/// The code without comments and with string and character literals emptied, so that a path
/// in a doc comment or a message counts for nothing. Line breaks are kept.
fn strip(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let mut i = 0;
    let ident = |ch: char| ch.is_alphanumeric() || ch == '_';
    while i < c.len() {
        if c[i] == '/' && c.get(i + 1) == Some(&'/') {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if c[i] == '/' && c.get(i + 1) == Some(&'*') {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if c[i] == '\n' {
                        out.push('\n');
                    }
                    i += 1;
                }
            }
        } else if c[i] == 'r' && (i == 0 || !ident(c[i - 1])) && matches!(c.get(i + 1), Some('"') | Some('#')) {
            // raw string r"…", r#"…"#
            let mut j = i + 1;
            let mut hashes = 0;
            while c.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if c.get(j) != Some(&'"') {
                out.push(c[i]);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= c.len() {
                    break;
                }
                if c[j] == '"' && (1..=hashes).all(|k| c.get(j + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                if c[j] == '\n' {
                    out.push('\n');
                }
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c[i] == '"' {
            i += 1;
            while i < c.len() && c[i] != '"' {
                if c[i] == '\\' {
                    i += 1;
                }
                if c.get(i) == Some(&'\n') {
                    out.push('\n');
                }
                i += 1;
            }
            i += 1;
            out.push_str("\"\"");
        } else if c[i] == '\'' {
            // a character literal ('a', '\n', '\u{1F600}', '"') or a lifetime ('a)
            if c.get(i + 1) == Some(&'\\') {
                let mut j = i + 2;
                while j < c.len() && c[j] != '\'' {
                    j += 1;
                }
                i = j + 1;
                out.push_str("' '");
            } else if c.get(i + 2) == Some(&'\'') {
                i += 3;
                out.push_str("' '");
            } else {
                out.push('\'');
                i += 1;
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// The code without the items marked `#[cfg(test)]` (a test module, a test-only function or
/// import): from the attribute to the item's closing `;` or `}`.
fn drop_test_items(code: &str) -> String {
    const MARK: &str = "#[cfg(test)]";
    let c: Vec<char> = code.chars().collect();
    let mark: Vec<char> = MARK.chars().collect();
    let mut out = String::with_capacity(code.len());
    let mut i = 0;
    while i < c.len() {
        if c[i..].starts_with(&mark) {
            let mut j = i + mark.len();
            let (mut round, mut square, mut curly) = (0i32, 0i32, 0i32);
            while j < c.len() {
                match c[j] {
                    '(' => round += 1,
                    ')' => round -= 1,
                    '[' => square += 1,
                    ']' => square -= 1,
                    '{' => curly += 1,
                    '}' => {
                        curly -= 1;
                        if curly == 0 && round == 0 && square == 0 {
                            j += 1;
                            break;
                        }
                    }
                    ';' if round == 0 && square == 0 && curly == 0 => {
                        j += 1;
                        break;
                    }
                    _ => {}
                }
                j += 1;
            }
            out.extend(c[i..j].iter().filter(|&&ch| ch == '\n'));
            i = j;
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

#[derive(Debug, PartialEq)]
enum Tok {
    Ident(String),
    Colons,
    Open,
    Close,
    Comma,
    Other,
}

fn tokens(code: &str) -> Vec<(Tok, usize)> {
    let c: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let (mut i, mut line) = (0, 1);
    while i < c.len() {
        let ch = c[i];
        if ch == '\n' {
            line += 1;
            i += 1;
        } else if ch.is_whitespace() {
            i += 1;
        } else if ch.is_alphabetic() || ch == '_' || ch == '$' {
            let start = i;
            i += 1;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            out.push((Tok::Ident(c[start..i].iter().collect()), line));
        } else if ch == ':' && c.get(i + 1) == Some(&':') {
            out.push((Tok::Colons, line));
            i += 2;
        } else {
            out.push((
                match ch {
                    '{' => Tok::Open,
                    '}' => Tok::Close,
                    ',' => Tok::Comma,
                    _ => Tok::Other,
                },
                line,
            ));
            i += 1;
        }
    }
    out
}

/// The paths (their first segments, enough to name a node) that a path tree starting at token
/// `i` (just after a `::`) spells out: `a::b`, `{a::b, c}`, `a::{b, c::d}`.
fn path_tree(t: &[(Tok, usize)], mut i: usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    let mut path = prefix;
    loop {
        match t.get(i).map(|x| &x.0) {
            Some(Tok::Ident(s)) => {
                path.push(s.clone());
                if t.get(i + 1).map(|x| &x.0) == Some(&Tok::Colons) {
                    i += 2;
                } else {
                    out.push(path);
                    return;
                }
            }
            Some(Tok::Open) => {
                // a group: each entry at depth 1 is a subtree
                let mut j = i + 1;
                let mut entry_start = true;
                let mut depth = 1;
                while j < t.len() && depth > 0 {
                    match t[j].0 {
                        Tok::Open => depth += 1,
                        Tok::Close => depth -= 1,
                        Tok::Comma if depth == 1 => {
                            entry_start = true;
                            j += 1;
                            continue;
                        }
                        _ => {}
                    }
                    if entry_start && depth == 1 {
                        path_tree(t, j, path.clone(), out);
                        entry_start = false;
                    }
                    j += 1;
                }
                return;
            }
            _ => {
                out.push(path);
                return;
            }
        }
    }
}

struct Import {
    file: PathBuf,
    line: usize,
    from: String,
    to: String,
    path: String,
}

/// Every cross-node import of one file, and the paths that resolve to no known node.
fn imports_of(rel: &Path, src: &str, imports: &mut Vec<Import>, unknown: &mut Vec<String>) {
    let module = module_path(rel);
    let from = node_of(&module);
    let code = drop_test_items(&strip(src));
    let t = tokens(&code);
    for k in 0..t.len() {
        let Tok::Ident(head) = &t[k].0 else { continue };
        if head != "crate" && head != "super" {
            continue;
        }
        // only the first segment of a path (not `a::super`, not `$crate`)
        if k > 0 && t[k - 1].0 == Tok::Colons {
            continue;
        }
        if t.get(k + 1).map(|x| &x.0) != Some(&Tok::Colons) {
            continue;
        }
        let mut paths = Vec::new();
        path_tree(&t, k + 2, vec![head.clone()], &mut paths);
        for p in paths {
            // resolve to an absolute module path below the crate root
            let mut abs: Vec<String> = Vec::new();
            let mut segs = p.iter().peekable();
            if segs.peek().map(|s| s.as_str()) == Some("crate") {
                segs.next();
            } else {
                abs = module.clone();
                while segs.peek().map(|s| s.as_str()) == Some("super") {
                    segs.next();
                    abs.pop();
                }
            }
            abs.extend(segs.cloned());
            if abs.is_empty() {
                continue;
            }
            if let Some(&(_, node)) = ROOT_NAMES.iter().find(|(n, _)| *n == abs[0]) {
                abs = vec![node.to_string()];
            }
            let to = node_of(&abs);
            if layer_of(&to).is_none() {
                unknown.push(format!("{}:{}: `{}` names no layer", rel.display(), t[k].1, p.join("::")));
                continue;
            }
            if to != from {
                imports.push(Import {
                    file: rel.to_path_buf(),
                    line: t[k].1,
                    from: from.clone(),
                    to,
                    path: p.join("::"),
                });
            }
        }
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// Tarjan's strongly connected components with more than one node (the cycles).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct S<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut S<'a>, v: &'a str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on.insert(v);
        if let Some(ws) = s.g.get(v) {
            for w in ws {
                if !s.index.contains_key(w.as_str()) {
                    visit(s, w);
                    let l = s.low[w.as_str()].min(s.low[v]);
                    s.low.insert(v, l);
                } else if s.on.contains(w.as_str()) {
                    let l = s.index[w.as_str()].min(s.low[v]);
                    s.low.insert(v, l);
                }
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = S {
        g: graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

fn show((layer, rank): (usize, usize)) -> String {
    format!("layer {layer}.{rank}")
}

#[test]
fn layers_import_only_downward_and_without_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let (mut imports, mut problems) = (Vec::new(), Vec::new());
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut checked = 0;
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let root = rel == Path::new("lib.rs") || rel == Path::new("main.rs") || rel.starts_with("bin");
        if root {
            continue;
        }
        checked += 1;
        let from = node_of(&module_path(rel));
        if layer_of(&from).is_none() {
            problems.push(format!("{}: in no layer (add it to LAYERS and to the table in src/lib.rs)", rel.display()));
            continue;
        }
        graph.entry(from).or_default();
        imports_of(rel, &std::fs::read_to_string(f).unwrap(), &mut imports, &mut problems);
    }
    for im in &imports {
        graph.entry(im.from.clone()).or_default().insert(im.to.clone());
        let (a, b) = (layer_of(&im.from).unwrap(), layer_of(&im.to).unwrap());
        if b > a {
            problems.push(format!(
                "{}:{}: {} ({}) imports `{}` from {} ({}), above it",
                im.file.display(),
                im.line,
                im.from,
                show(a),
                im.path,
                im.to,
                show(b)
            ));
        }
    }
    for cycle in cycles(&graph) {
        let mut msg = format!("an import cycle between {}:", cycle.join(", "));
        for im in imports.iter().filter(|im| cycle.contains(&im.from) && cycle.contains(&im.to)) {
            msg += &format!("\n    {}:{}: {} → {} (`{}`)", im.file.display(), im.line, im.from, im.to, im.path);
        }
        problems.push(msg);
    }
    println!("layer check: {checked} files, {} cross-part imports", imports.len());
    for (from, to) in &graph {
        let to: Vec<&str> = to.iter().map(|s| s.as_str()).collect();
        println!(
            "  {from} ({}) → {}",
            show(layer_of(from).unwrap()),
            if to.is_empty() { "-".into() } else { to.join(", ") }
        );
    }
    if problems.is_empty() {
        println!("no upward import, no cycle");
    }
    assert!(problems.is_empty(), "{} layer violations:\n{}", problems.len(), problems.join("\n"));
}

#[test]
fn the_parser_sees_paths_and_skips_comments_strings_and_tests() {
    let src = r##"
use crate::model::{Model, force::Force};
use crate::physics::{forces::spring, hair::{guide, head}};
use super::super::super::time::driver; // crate::io in a comment
/* crate::io::obj in a block */
const S: &str = "crate::io::plot";
const R: &str = r#"crate::io::render"#;
fn f<'a>(c: char) -> bool { c == '"' && crate::linalg::sparse::ok() }
#[cfg(test)]
mod tests {
    use crate::experiments;
}
"##;
    let (mut imports, mut unknown) = (Vec::new(), Vec::new());
    imports_of(Path::new("physics/hair/x.rs"), src, &mut imports, &mut unknown);
    let got: Vec<(&str, &str)> = imports.iter().map(|i| (i.to.as_str(), i.path.as_str())).collect();
    assert_eq!(
        got,
        [
            ("model", "crate::model::Model"),
            ("model", "crate::model::force::Force"),
            ("physics::forces", "crate::physics::forces::spring"),
            ("time", "super::super::super::time::driver"),
            ("linalg", "crate::linalg::sparse::ok"),
        ]
    );
    assert!(unknown.is_empty(), "{unknown:?}");
    let mut unknown = Vec::new();
    imports_of(Path::new("time/driver.rs"), "use crate::forces::Force;", &mut Vec::new(), &mut unknown);
    assert_eq!(unknown.len(), 1);
}
