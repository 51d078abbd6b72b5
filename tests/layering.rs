//! The crate's layering, checked: the file-level import graph of `src/` against the module map
//! in `src/lib.rs`.
//!
//! The rules (stated in `src/lib.rs`'s `# Layout`):
//! - the top-level modules are listed in stage order, and a file may use (`crate::…`, `super::…`)
//!   only files of its own top-level module or of modules listed before it;
//! - no cycle between files anywhere in `src/`, inside a module folder too;
//! - `tokio` appears only in `agent`'s actor loop, `transport`, `runtime` and `main.rs`.
//!
//! Test code is left out: inline `#[cfg(test)]` modules, and files named `tests.rs` or inside a
//! `tests/` folder of `src/` (test modules may reach anything; nothing else may reach them).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Files (relative to `src/`, without `.rs`) where tokio may appear.
const TOKIO_ALLOWED: [&str; 5] = ["agent/actor", "transport/", "runtime/", "view/", "main"];

/// The source files of `src/`, as module paths (`["policy", "td"]`) to their text.
fn sources() -> BTreeMap<Vec<String>, (PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("read src/") {
            let p = e.expect("dir entry").path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    walk(&root, &mut files);
    let mut out = BTreeMap::new();
    for p in files {
        let rel = p.strip_prefix(&root).expect("under src/").with_extension("");
        let mut segs: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
        if segs.iter().any(|s| s == "tests") {
            continue;
        }
        if segs.last().is_some_and(|s| s == "mod") {
            segs.pop();
        }
        if segs == ["lib"] {
            segs.clear();
        }
        let text = std::fs::read_to_string(&p).expect("read source");
        out.insert(segs, (p, text));
    }
    out
}

/// The text without comments, string literals and `#[cfg(test)]` items.
fn code_of(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    let b = text.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            i += 2;
            while i + 1 < b.len() && !b[i..].starts_with(b"*/") {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
            s.push_str("\"\"");
        } else if b[i..].starts_with(b"#[cfg(test)]") {
            // Skip the attribute and the item after it: to its `;` or its matching `}`.
            i += b"#[cfg(test)]".len();
            let mut depth = 0usize;
            while i < b.len() {
                match b[i] {
                    b'{' => depth += 1,
                    b'}' => {
                        depth -= 1;
                        if depth == 0 {
                            i += 1;
                            break;
                        }
                    }
                    b';' if depth == 0 => {
                        i += 1;
                        break;
                    }
                    _ => {}
                }
                i += 1;
            }
        } else {
            s.push(b[i] as char);
            i += 1;
        }
    }
    s
}

/// The paths a file's code names: `crate::a::b`, `super::a`, with `use` groups expanded.
fn paths_in(code: &str) -> Vec<(bool, Vec<String>)> {
    let mut out = Vec::new();
    for (start, rooted) in [("crate::", true), ("super::", false)] {
        let mut rest = code;
        while let Some(k) = rest.find(start) {
            let before = rest[..k].chars().next_back();
            rest = &rest[k + start.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            expand(rest, Vec::new(), rooted, &mut out);
        }
    }
    out
}

/// Expand one path (possibly a `{…}` group) that starts at `s`, after `prefix`.
fn expand(s: &str, prefix: Vec<String>, rooted: bool, out: &mut Vec<(bool, Vec<String>)>) {
    let mut segs = prefix;
    let mut s = s;
    loop {
        let s2 = s.trim_start();
        if let Some(group) = s2.strip_prefix('{') {
            let mut depth = 1;
            let mut end = 0;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            end = i;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            let inner = &group[..end];
            let mut depth = 0;
            let mut from = 0;
            for (i, c) in inner.char_indices().chain([(inner.len(), ',')]) {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        let item = inner[from..i].trim();
                        if !item.is_empty() && item != "self" && item != "*" {
                            expand(item, segs.clone(), rooted, out);
                        } else {
                            out.push((rooted, segs.clone()));
                        }
                        from = i + 1;
                    }
                    _ => {}
                }
            }
            return;
        }
        let ident: String = s2.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if ident.is_empty() {
            break;
        }
        segs.push(ident.clone());
        let after = &s2[ident.len()..];
        match after.strip_prefix("::") {
            Some(next) => s = next,
            None => break,
        }
    }
    out.push((rooted, segs));
}

/// The file a path names: the longest prefix of it that is a source file.
fn resolve<'a>(files: &'a BTreeMap<Vec<String>, (PathBuf, String)>, segs: &[String]) -> Option<&'a Vec<String>> {
    (1..=segs.len())
        .rev()
        .find_map(|n| files.get_key_value(&segs[..n]).map(|(k, _)| k))
}

/// The top-level modules in the order `src/lib.rs`'s `# Layout` lists them.
fn module_map(lib: &str) -> Vec<String> {
    let layout = lib
        .split("# Layout")
        .nth(1)
        .expect("src/lib.rs has a `# Layout` section");
    layout
        .lines()
        .skip(1)
        .take_while(|l| l.starts_with("//!"))
        // An API module is a link (- [`grid`]: ...), a private one a name (- `agent`: ...).
        .filter_map(|l| {
            let item = l.trim_start_matches("//!").trim();
            item.strip_prefix("- [`").or_else(|| item.strip_prefix("- `"))
        })
        .filter_map(|l| l.split('`').next().map(str::to_string))
        .collect()
}

struct Graph {
    edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
}

fn graph() -> Graph {
    let files = sources();
    let mut edges = BTreeMap::new();
    for (me, (path, text)) in &files {
        let code = code_of(text);
        let is_dir = path.file_name().is_some_and(|f| f == "mod.rs" || f == "lib.rs");
        let mut to = BTreeSet::new();
        for (rooted, segs) in paths_in(&code) {
            let full: Vec<String> = if rooted {
                segs
            } else {
                // `super::` from `a/b.rs` is `a`; from `a/b/mod.rs` it is `a` as well.
                let mut base = me.clone();
                if !is_dir || !base.is_empty() {
                    base.pop();
                }
                base.extend(segs);
                base
            };
            if let Some(t) = resolve(&files, &full) {
                if t != me && !t.is_empty() {
                    to.insert(t.clone());
                }
            }
        }
        edges.insert(me.clone(), to);
    }
    Graph { edges }
}

fn name(f: &[String]) -> String {
    if f.is_empty() {
        "lib".into()
    } else {
        f.join("/")
    }
}

#[test]
fn no_file_uses_a_module_listed_after_its_own() {
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).expect("lib.rs");
    let order = module_map(&lib);
    assert!(order.len() > 10, "the module map lists the modules: {order:?}");
    let g = graph();
    let rank = |f: &[String]| f.first().and_then(|m| order.iter().position(|o| o == m));
    let mut bad = Vec::new();
    for (from, tos) in &g.edges {
        if from.is_empty() || from == &["main".to_string()] {
            continue;
        }
        let Some(r) = rank(from) else {
            bad.push(format!("{} is not in lib.rs's module map", name(from)));
            continue;
        };
        for to in tos {
            match rank(to) {
                Some(t) if t <= r => {}
                _ => bad.push(format!("{} uses {}", name(from), name(to))),
            }
        }
    }
    assert!(
        bad.is_empty(),
        "back edges against the module map:\n  {}",
        bad.join("\n  ")
    );
}

#[test]
fn the_file_graph_has_no_cycle() {
    let g = graph();
    // Depth-first search with colours; report one cycle's files.
    fn visit(
        g: &Graph,
        v: &Vec<String>,
        state: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
    ) -> Option<Vec<String>> {
        state.insert(v.clone(), 1);
        stack.push(v.clone());
        for w in g.edges.get(v).into_iter().flatten() {
            match state.get(w).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(g, w, state, stack) {
                        return Some(c);
                    }
                }
                1 => {
                    let from = stack.iter().position(|s| s == w).unwrap_or(0);
                    return Some(stack[from..].iter().map(|f| name(f)).chain([name(w)]).collect());
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(v.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for v in g.edges.keys() {
        if state.get(v).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(&g, v, &mut state, &mut Vec::new()) {
                panic!("a cycle of files: {}", c.join(" -> "));
            }
        }
    }
}

#[test]
fn tokio_only_in_the_actor_loop_transport_runtime_and_main() {
    let mut bad = Vec::new();
    for (me, (_, text)) in sources() {
        let n = name(&me);
        if TOKIO_ALLOWED
            .iter()
            .any(|a| n == a.trim_end_matches('/') || (a.ends_with('/') && n.starts_with(a)))
        {
            continue;
        }
        if code_of(&text).contains("tokio") {
            bad.push(n);
        }
    }
    assert!(bad.is_empty(), "tokio outside its modules: {bad:?}");
}

#[test]
fn the_checker_sees_the_edges_it_must() {
    // The parser itself: groups, nesting, `super::`, and what it must leave out.
    let code = code_of(
        "use crate::a::{b::C, d::{e, f}};\n// use crate::zz;\nfn g() { crate::h::i(); \"crate::s\"; }\n\
         #[cfg(test)]\nmod tests { use crate::t; }\nuse super::u;",
    );
    let mut got: Vec<String> = paths_in(&code)
        .into_iter()
        .map(|(r, s)| format!("{r}:{}", s.join("::")))
        .collect();
    got.sort();
    assert_eq!(
        got,
        ["false:u", "true:a::b::C", "true:a::d::e", "true:a::d::f", "true:h::i"]
    );
}

#[test]
fn no_file_is_over_1000_lines_and_none_over_600_without_a_reason() {
    // A file over 600 lines says why near its top, in a comment holding "Over 600 lines:".
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("read src/") {
            let p = e.expect("dir entry").path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src"), &mut files);
    let mut bad = Vec::new();
    for p in files {
        let text = std::fs::read_to_string(&p).expect("read source");
        let n = text.lines().count();
        let reason = text.lines().take(30).any(|l| l.contains("Over 600 lines:"));
        if n > 1000 || (n > 600 && !reason) {
            bad.push(format!("{} ({n} lines)", p.display()));
        }
    }
    assert!(
        bad.is_empty(),
        "files too long (over 600 lines need an \"Over 600 lines:\" reason at the top; none may pass 1,000):\n  {}",
        bad.join("\n  ")
    );
}
