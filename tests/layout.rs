//! The module import graph of both crates has no circle: each module's imports are read
//! from its `crate::…`, `super::…`, `self::…` and submodule paths (test modules and
//! comments dropped), and the graph's strongly connected components must
//! all be single modules. `cargo test --release --test layout -- --nocapture` prints the
//! graph, one module and its imports per line, then the same graph with each folder as
//! one node, which must have no circle either: the folders are the stages of the data
//! flow, each leaning only on those before it. No source file is over 1000 lines, and
//! the solver's root holds at most 8 files.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, &mut out);
    out.sort();
    out
}

/// Module name (`exec::rundir`; `crate` for the root) → its file.
fn modules(src: &Path) -> BTreeMap<String, PathBuf> {
    let files = rust_files(src);
    let has_lib = src.join("lib.rs").exists();
    let mut out = BTreeMap::new();
    for p in files {
        let rel = p.strip_prefix(src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        let last = parts.last().unwrap().clone();
        // The binary beside a library reaches it by the crate's name, not `crate::`.
        if last == "main" && has_lib && parts.len() == 1 {
            continue;
        }
        if matches!(last.as_str(), "mod" | "lib" | "main") {
            parts.pop();
        }
        let name = if parts.is_empty() {
            "crate".to_string()
        } else {
            parts.join("::")
        };
        out.insert(name, p);
    }
    out
}

/// The code of a file without its test modules and comments. An inline `#[cfg(test)] mod
/// … {` ends the code (test modules come last); a `#[cfg(test)] mod tests;` declaration is
/// dropped alone, so re-exports after it still count; any other `#[cfg(test)]` item is
/// read as code.
fn code(path: &Path) -> String {
    code_of(&std::fs::read_to_string(path).unwrap())
}

/// [`code`] of a file's text.
fn code_of(text: &str) -> String {
    let lines: Vec<&str> = text
        .lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        if lines[i].trim() == "#[cfg(test)]" {
            let next = lines[i + 1..].iter().position(|l| !l.trim().is_empty());
            if let Some(k) = next.map(|k| i + 1 + k) {
                let item = lines[k].trim();
                let item = item.strip_prefix("pub(crate) ").unwrap_or(item);
                let item = item.strip_prefix("pub ").unwrap_or(item);
                if item.starts_with("mod ") && item.ends_with('{') {
                    break;
                }
                if item.starts_with("mod ") && item.ends_with(';') {
                    i = k + 1;
                    continue;
                }
            }
        }
        out.push(lines[i]);
        i += 1;
    }
    out.join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The paths a file names that start with `crate`, `super`, `self` or one of its own
/// submodules, as segment lists (one level of `{…}` groups expanded).
fn paths(code: &str, children: &BTreeSet<String>) -> Vec<Vec<String>> {
    let chars: Vec<char> = code.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        if !is_ident(chars[i]) || (i > 0 && (is_ident(chars[i - 1]) || chars[i - 1] == ':')) {
            i += 1;
            continue;
        }
        let start = i;
        while i < chars.len() && is_ident(chars[i]) {
            i += 1;
        }
        let head: String = chars[start..i].iter().collect();
        if !(matches!(head.as_str(), "crate" | "super" | "self") || children.contains(&head)) {
            continue;
        }
        let mut segs = vec![head];
        while i + 1 < chars.len() && chars[i] == ':' && chars[i + 1] == ':' {
            i += 2;
            if i < chars.len() && chars[i] == '{' {
                let end = (i..chars.len())
                    .find(|&k| chars[k] == '}')
                    .unwrap_or(chars.len());
                let group: String = chars[i + 1..end].iter().collect();
                for item in group.split(',') {
                    let item: Vec<String> = item
                        .trim()
                        .split("::")
                        .map(|s| s.trim().chars().take_while(|c| is_ident(*c)).collect())
                        .filter(|s: &String| !s.is_empty())
                        .collect();
                    let mut p = segs.clone();
                    p.extend(item);
                    out.push(p);
                }
                i = end;
                segs.clear();
                break;
            }
            let s = i;
            while i < chars.len() && is_ident(chars[i]) {
                i += 1;
            }
            segs.push(chars[s..i].iter().collect());
        }
        if segs.len() > 1 {
            out.push(segs);
        }
    }
    out
}

/// Module → the modules it imports.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules(src);
    let mut g = BTreeMap::new();
    for (name, path) in &mods {
        let code = code(path);
        let here: Vec<String> = if name == "crate" {
            Vec::new()
        } else {
            name.split("::").map(String::from).collect()
        };
        let children: BTreeSet<String> = code
            .lines()
            .filter_map(|l| {
                let l = l.trim();
                let l = l.strip_prefix("pub ").unwrap_or(l);
                let l = l.strip_prefix("pub(crate) ").unwrap_or(l);
                let rest = l.strip_prefix("mod ")?.strip_suffix(';')?;
                Some(rest.trim().to_string())
            })
            .collect();
        let mut deps = BTreeSet::new();
        for p in paths(&code, &children) {
            let mut full = here.clone();
            let mut rest = p.as_slice();
            match rest[0].as_str() {
                "crate" => {
                    full.clear();
                    rest = &rest[1..];
                }
                "super" => {
                    while rest.first().is_some_and(|s| s == "super") {
                        full.pop();
                        rest = &rest[1..];
                    }
                }
                "self" => rest = &rest[1..],
                _ => {}
            }
            full.extend(rest.iter().cloned());
            // The longest prefix that names a module.
            if let Some(m) = (1..=full.len())
                .rev()
                .map(|k| full[..k].join("::"))
                .find(|m| mods.contains_key(m))
            {
                if &m != name {
                    deps.insert(m);
                }
            }
        }
        g.insert(name.clone(), deps);
    }
    g
}

/// The graph of a crate's top-level modules: a folder and everything in it is one node,
/// so a circle here is two stages of the data flow that lean on each other.
fn folders(g: &BTreeMap<String, BTreeSet<String>>) -> BTreeMap<String, BTreeSet<String>> {
    let top = |m: &str| m.split("::").next().unwrap().to_string();
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, deps) in g {
        let from = top(m);
        let entry = out.entry(from.clone()).or_default();
        for d in deps {
            let to = top(d);
            // The crate root re-exports and declares every stage: it sits above them all.
            if to != from && from != "crate" && to != "crate" {
                entry.insert(to);
            }
        }
    }
    out
}

/// The strongly connected components of more than one module (Tarjan).
fn circles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct State<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(s: &mut State<'a>, v: &'a str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on.insert(v);
        for w in &s.g[v] {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.on.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            loop {
                let w = s.stack.pop().unwrap();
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
    let mut s = State {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

fn check(krate: &str) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(krate)
        .join("src");
    let g = graph(&src);
    println!("{krate}:");
    for (m, deps) in &g {
        println!(
            "  {m}: {}",
            deps.iter().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    let found = circles(&g);
    let edges: usize = g.values().map(|d| d.len()).sum();
    println!(
        "  {} modules, {edges} imports, {} circles",
        g.len(),
        found.len()
    );
    assert!(found.is_empty(), "{krate}: import circles {found:?}");
    let stages = folders(&g);
    println!("  folders (a folder and its files as one):");
    for (m, deps) in &stages {
        println!(
            "    {m}: {}",
            deps.iter().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    let found = circles(&stages);
    assert!(found.is_empty(), "{krate}: folder circles {found:?}");
    // The reader must see something: a graph of the stages, not an empty parse.
    assert!(
        g.len() > 10 && edges > 20,
        "{krate}: {} modules, {edges} imports",
        g.len()
    );
}

#[test]
fn the_orchestrator_imports_without_circles() {
    check("orchestrator");
}

#[test]
fn the_solver_imports_without_circles() {
    check("solver");
}

#[test]
fn a_circle_is_found() {
    // The check itself: a two-module circle and a three-module one, beside a chain.
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec!["b"]),
        ("b", vec!["a", "c"]),
        ("c", vec![]),
        ("d", vec!["e"]),
        ("e", vec!["f"]),
        ("f", vec!["d", "c"]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
    .collect();
    assert_eq!(
        circles(&g),
        vec![
            vec!["a".to_string(), "b".into()],
            vec!["d".into(), "e".into(), "f".into()]
        ]
    );
    // Folders: `a::x` → `b` and `b::y` → `a` is a circle of folders though not of modules.
    let g: BTreeMap<String, BTreeSet<String>> = [
        ("a", vec![]),
        ("a::x", vec!["b"]),
        ("b", vec![]),
        ("b::y", vec!["a"]),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.into_iter().map(String::from).collect()))
    .collect();
    assert!(circles(&g).is_empty());
    assert_eq!(
        circles(&folders(&g)),
        vec![vec!["a".to_string(), "b".into()]]
    );
    // The code reader: a test-only function is code, a test module declaration is not,
    // a re-export after it is, and an inline test module ends the file.
    let text = "use crate::a::X;\n#[cfg(test)]\nfn probe() { crate::b::y() }\n#[cfg(test)]\nmod tests;\npub use crate::c::Z; // crate::d\n#[cfg(test)]\npub(crate) mod tests2 {\n    use crate::e::W;\n}\n";
    let kept = code_of(text);
    for (piece, want) in [
        ("crate::a", true),
        ("crate::b", true),
        ("mod tests;", false),
        ("crate::c", true),
        ("crate::d", false),
        ("crate::e", false),
    ] {
        assert_eq!(kept.contains(piece), want, "{piece} in {kept:?}");
    }
    // And the path reader: grouped, nested-super and child-module paths.
    let children: BTreeSet<String> = ["implicit".to_string()].into();
    let p = paths(
        "use crate::{db::Db, model::number::fmt};\nuse super::super::x::Y;\nuse implicit::Z;",
        &children,
    );
    assert_eq!(
        p,
        vec![
            vec!["crate", "db", "Db"],
            vec!["crate", "model", "number", "fmt"],
            vec!["super", "super", "x", "Y"],
            vec!["implicit", "Z"],
        ]
        .into_iter()
        .map(|v| v.into_iter().map(String::from).collect::<Vec<_>>())
        .collect::<Vec<_>>()
    );
}

/// Files allowed over [`MAX_LINES`], each with the reason. None today.
const LONG_FILES: &[(&str, &str)] = &[];

/// A source file longer than this holds more than one concept.
const MAX_LINES: usize = 1000;

/// The files of `krate/src` over [`MAX_LINES`] lines that are not named in [`LONG_FILES`].
fn long_files(krate: &str) -> Vec<(String, usize)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut out = Vec::new();
    for p in rust_files(&root.join(krate).join("src")) {
        let rel = p
            .strip_prefix(&root)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let lines = std::fs::read_to_string(&p).unwrap().lines().count();
        if lines > MAX_LINES && !LONG_FILES.iter().any(|(f, _)| *f == rel) {
            out.push((rel, lines));
        }
    }
    out
}

#[test]
fn no_source_file_is_over_1000_lines() {
    let mut long = long_files("solver");
    long.extend(long_files("orchestrator"));
    assert!(long.is_empty(), "files over {MAX_LINES} lines: {long:?}");
    // The count itself: the whole crate, read as one file, is far over the limit.
    let total: usize = rust_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../solver/src"))
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap().lines().count())
        .sum();
    assert!(total > 10 * MAX_LINES, "solver/src: {total} lines in all");
}

#[test]
fn the_solver_root_holds_at_most_8_files() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../solver/src");
    let files: Vec<String> = std::fs::read_dir(&src)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert!(files.len() <= 8, "solver/src holds {files:?}");
    assert!(files.iter().any(|f| f == "lib.rs"), "solver/src: {files:?}");
}
