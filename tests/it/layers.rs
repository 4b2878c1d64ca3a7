//! The layout's invariants, checked from the source: the import graph of `src/` has no circle,
//! every import between folders points down the list in `src/lib.rs`, only `runtime::transport`
//! names iceoryx2, and the pure folders name nothing that does I/O.
//!
//! The scanner reads `use` trees (`crate::`, `super::`, `self::` and child modules), inline
//! `crate::`/`super::` paths and `child::` paths, in code outside comments and `#[cfg(test)]`
//! modules; each path points at the longest module it names.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The folders of `src/`, bottom first: each may import only from folders before it.
const LAYERS: [&str; 11] =
    ["model", "search", "protocol", "config", "agents", "rundir", "export", "runtime", "tools", "sdk", "cli"];

type Module = Vec<String>;

struct Source {
    module: Module,
    path: PathBuf,
    /// Code without comments and without the `#[cfg(test)]` module.
    code: String,
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Comment lines dropped, trailing `// …` cut (outside strings, roughly), and everything from the
/// first top-level `#[cfg(test)]` on (the tests sit at the end of each file).
fn code_of(text: &str) -> String {
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("#[cfg(test)]") {
            break;
        }
        let t = line.trim_start();
        if t.starts_with("//") {
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    out
}

fn sources(root: &Path) -> Vec<Source> {
    let src = root.join("src");
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    files.sort();
    files
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|n| n != "main.rs" && n != "lib.rs") || p.parent() != Some(&src))
        .map(|p| {
            let rel = p.strip_prefix(&src).unwrap().with_extension("");
            let mut module: Module = rel.iter().map(|s| s.to_string_lossy().to_string()).collect();
            if module.last().is_some_and(|l| l == "mod") {
                module.pop();
            }
            let code = code_of(&std::fs::read_to_string(&p).unwrap());
            Source { module, path: p, code }
        })
        .collect()
}

/// `mod name;` declarations of a file.
fn children(code: &str) -> Vec<String> {
    code.lines()
        .filter_map(|l| {
            let t = l.trim();
            let t = t.strip_prefix("pub(crate) ").or_else(|| t.strip_prefix("pub ")).unwrap_or(t);
            t.strip_prefix("mod ")?.strip_suffix(';').map(str::to_string)
        })
        .collect()
}

/// The paths of a `use` tree, e.g. `crate::a::{b, c::{d as e}}` → `crate::a::b`, `crate::a::c::d`.
fn expand(tree: &str) -> Vec<Vec<String>> {
    let tree = tree.trim();
    if let (Some(open), Some(close)) = (tree.find('{'), tree.rfind('}')) {
        let head: Vec<String> = tree[..open].trim_end_matches("::").split("::").map(|s| s.trim().to_string()).collect();
        let inner = &tree[open + 1..close];
        let (mut depth, mut start, mut parts) = (0, 0, Vec::new());
        for (i, ch) in inner.char_indices() {
            match ch {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    parts.push(&inner[start..i]);
                    start = i + 1;
                }
                _ => {}
            }
        }
        parts.push(&inner[start..]);
        parts
            .into_iter()
            .filter(|p| !p.trim().is_empty())
            .flat_map(expand)
            .map(|tail| head.iter().filter(|h| !h.is_empty()).cloned().chain(tail).collect())
            .collect()
    } else {
        let path = tree.split(" as ").next().unwrap_or("");
        let mut segs: Vec<String> = path.split("::").map(|s| s.trim().to_string()).collect();
        if segs.last().is_some_and(|l| l == "self" || l == "*") {
            segs.pop();
        }
        vec![segs]
    }
}

/// Every `use` tree of a file.
fn use_trees(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("use ") {
        let before = rest[..i].chars().last();
        let after = &rest[i + 4..];
        if before.is_none_or(|c| c.is_whitespace() || c == ';' || c == '{' || c == '}') {
            let end = after.find(';').unwrap_or(after.len());
            out.push(after[..end].to_string());
            rest = &after[end..];
        } else {
            rest = after;
        }
    }
    out
}

/// Inline paths starting with `prefix` (`crate::`, `super::`, `child::`), as segments.
fn inline_paths(code: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(i) = code[from..].find(prefix) {
        let at = from + i;
        from = at + prefix.len();
        let before = code[..at].chars().last();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let tail: String = code[at..].chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
        out.push(tail.split("::").filter(|s| !s.is_empty()).map(str::to_string).collect());
    }
    out
}

/// The absolute module path of `segs` as written in `module`, if it is inside this crate.
fn absolute(module: &Module, kids: &[String], segs: &[String]) -> Option<Vec<String>> {
    let first = segs.first()?;
    let mut base: Vec<String> = match first.as_str() {
        "crate" => Vec::new(),
        "self" => module.clone(),
        "super" => module.clone(),
        c if kids.iter().any(|k| k == c) => module.clone(),
        _ => return None,
    };
    let mut rest = segs;
    if first == "crate" || first == "self" {
        rest = &segs[1..];
    }
    while rest.first().is_some_and(|s| s == "super") {
        base.pop();
        rest = &rest[1..];
    }
    base.extend(rest.iter().cloned());
    Some(base)
}

/// The import graph: file module → the modules it imports.
fn graph(srcs: &[Source]) -> BTreeMap<Module, BTreeSet<Module>> {
    let modules: BTreeSet<Module> = srcs.iter().map(|s| s.module.clone()).collect();
    let mut g = BTreeMap::new();
    for s in srcs {
        let kids = children(&s.code);
        let mut paths: Vec<Vec<String>> = use_trees(&s.code).iter().flat_map(|t| expand(t)).collect();
        paths.extend(inline_paths(&s.code, "crate::"));
        paths.extend(inline_paths(&s.code, "super::"));
        for k in &kids {
            paths.extend(inline_paths(&s.code, &format!("{k}::")));
        }
        let mut to = BTreeSet::new();
        for p in paths {
            let Some(abs) = absolute(&s.module, &kids, &p) else { continue };
            // The longest prefix that is a module of this crate.
            let target = (0..=abs.len()).rev().map(|n| abs[..n].to_vec()).find(|m| modules.contains(m));
            if let Some(t) = target
                && t != s.module
                && !t.is_empty()
            {
                to.insert(t);
            }
        }
        g.insert(s.module.clone(), to);
    }
    g
}

/// A circle of the graph, if there is one.
fn find_cycle(g: &BTreeMap<Module, BTreeSet<Module>>) -> Option<Vec<Module>> {
    fn visit(
        n: &Module,
        g: &BTreeMap<Module, BTreeSet<Module>>,
        state: &mut BTreeMap<Module, u8>,
        stack: &mut Vec<Module>,
    ) -> Option<Vec<Module>> {
        state.insert(n.clone(), 1);
        stack.push(n.clone());
        for m in g.get(n).into_iter().flatten() {
            match state.get(m).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == m).unwrap_or(0);
                    let mut c = stack[at..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(m, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.clone(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in g.keys() {
        if state.get(n).copied().unwrap_or(0) == 0
            && let Some(c) = visit(n, g, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

fn name(m: &Module) -> String {
    format!("crate::{}", m.join("::"))
}

#[test]
fn the_scanner_reads_use_trees_and_finds_circles() {
    let e = expand("crate::a::{b, c::{d as e, self}, f::*}");
    assert_eq!(
        e,
        vec![vec!["crate", "a", "b"], vec!["crate", "a", "c", "d"], vec!["crate", "a", "c"], vec!["crate", "a", "f"]]
    );
    let m = |s: &str| s.split("::").map(str::to_string).collect::<Module>();
    let g: BTreeMap<Module, BTreeSet<Module>> = [
        (m("a"), [m("b")].into_iter().collect()),
        (m("b"), [m("c")].into_iter().collect()),
        (m("c"), [m("a")].into_iter().collect()),
    ]
    .into_iter()
    .collect();
    assert_eq!(find_cycle(&g).map(|c| c.len()), Some(4));
    let dag: BTreeMap<Module, BTreeSet<Module>> =
        [(m("a"), [m("b"), m("c")].into_iter().collect()), (m("b"), [m("c")].into_iter().collect())]
            .into_iter()
            .collect();
    assert_eq!(find_cycle(&dag), None);
    assert_eq!(absolute(&m("x::y"), &[], &m("super::z")), Some(m("x::z")));
}

#[test]
fn the_import_graph_has_no_circle_and_points_down() {
    let srcs = sources(&crate::root());
    let g = graph(&srcs);
    // Not vacuous: the scanner sees the imports it must see.
    let edge = |a: &str, b: &str| {
        let m = |s: &str| s.split("::").map(str::to_string).collect::<Module>();
        g.get(&m(a)).is_some_and(|t| t.contains(&m(b)))
    };
    assert!(edge("agents::coordinator::cycle", "model::objective"), "the scanner missed a use tree");
    assert!(edge("cli", "cli::run"), "the scanner missed a child path");
    assert!(g.values().map(BTreeSet::len).sum::<usize>() > 100, "too few imports found");
    if let Some(c) = find_cycle(&g) {
        panic!("an import circle: {}", c.iter().map(name).collect::<Vec<_>>().join(" -> "));
    }
    let rank = |m: &Module| LAYERS.iter().position(|l| m.first().is_some_and(|f| f == l));
    let mut wrong = Vec::new();
    for (from, tos) in &g {
        let Some(rf) = rank(from) else {
            panic!("{} is in no folder of the layout ({LAYERS:?})", name(from));
        };
        for to in tos {
            match rank(to) {
                Some(rt) if rt < rf || from[0] == to[0] => {}
                _ => wrong.push(format!("{} -> {}", name(from), name(to))),
            }
        }
    }
    assert!(wrong.is_empty(), "imports that point up the layout {LAYERS:?}:\n{}", wrong.join("\n"));
}

#[test]
fn only_the_transport_names_iceoryx2() {
    let root = crate::root();
    let mut files = Vec::new();
    rs_files(&root.join("src"), &mut files);
    rs_files(&root.join("agents"), &mut files);
    let transport = root.join("src/runtime/transport.rs");
    let named: Vec<_> = files
        .iter()
        .filter(|p| **p != transport)
        .filter(|p| code_of(&std::fs::read_to_string(p).unwrap()).contains("iceoryx2"))
        .collect();
    assert!(named.is_empty(), "iceoryx2 named outside runtime/transport.rs: {named:?}");
    assert!(code_of(&std::fs::read_to_string(&transport).unwrap()).contains("use iceoryx2::"));
}

#[test]
fn the_pure_folders_do_no_io() {
    let io = ["std::fs", "std::io", "std::net", "std::thread", "std::env", "tokio", "iceoryx2", "libc", "println!"];
    let clocks = ["std::time", "Instant", "SystemTime", "std::process", "tracing"];
    let rules: [(&str, Vec<&str>); 5] = [
        ("export", io.iter().chain(&clocks).copied().collect()),
        ("model", io.iter().chain(&clocks).copied().collect()),
        ("search", io.iter().chain(&clocks).copied().collect()),
        // `Control::new` stamps the sender's pid (std::process::id); nothing else of the OS.
        ("protocol", io.iter().chain(&["tracing", "Instant", "SystemTime"]).copied().collect()),
        ("agents", io.iter().chain(&["Instant", "SystemTime", "std::process"]).copied().collect()),
    ];
    let srcs = sources(&crate::root());
    let mut found = Vec::new();
    for (folder, banned) in &rules {
        for s in srcs.iter().filter(|s| s.module.first().is_some_and(|f| f == folder)) {
            for b in banned {
                if s.code.contains(b) {
                    found.push(format!("{} names {b}", s.path.display()));
                }
            }
        }
    }
    assert!(found.is_empty(), "a pure folder touches the outside world:\n{}", found.join("\n"));
}
