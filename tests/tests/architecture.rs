//! No module imports a module that imports it back, in `magloc-shared`,
//! in `magloc-train`'s library and in the `magloc` binary's `cli`.
//!
//! The check reads the sources: every `crate::`, `super::` and `self::`
//! path in code (comments, doc comments and `#[cfg(test)] mod tests` left
//! out), `use` groups expanded, resolved to the longest module prefix that
//! exists, and the crate root's `pub use` re-exports resolved to the module
//! they come from. A module's edges to itself and to its ancestors that only
//! declare it are kept: a parent that dispatches to a child that reads the
//! parent's helpers is a cycle too.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module path (`pipeline::locator`), its source file and its code.
struct Module {
    file: PathBuf,
    code: String,
}

/// One edge: where it was seen.
type Edges = BTreeMap<(String, String), (PathBuf, usize)>;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The code of a file: comments out, the test module out.
fn code_of(src: &str) -> String {
    let mut out = String::with_capacity(src.len());
    let b = src.as_bytes();
    let mut i = 0;
    let mut in_str = false;
    while i < b.len() {
        let c = b[i];
        if in_str {
            // A string's contents are no code: blanked, lines kept.
            if c == b'\\' && i + 1 < b.len() {
                out.push_str(if b[i + 1] == b'\n' { "\n" } else { "  " });
                i += 2;
                continue;
            }
            if c == b'"' {
                in_str = false;
                out.push('"');
            } else {
                out.push(if c == b'\n' { '\n' } else { ' ' });
            }
            i += 1;
            continue;
        }
        if c == b'"' {
            in_str = true;
            out.push('"');
            i += 1;
        } else if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    if b[i] == b'\n' {
                        out.push('\n');
                    }
                    i += 1;
                }
            }
        } else if b[i..].starts_with(b"'\"'") {
            // The char literal '"' is not a string's start.
            out.push_str("' '");
            i += 3;
        } else {
            out.push(c as char);
            i += 1;
        }
    }
    // The test module is each file's last item (the crates' convention):
    // from its attribute on, the code is the tests'.
    let mut kept = String::new();
    let mut lines = out.lines().peekable();
    while let Some(l) = lines.next() {
        if l.trim() == "#[cfg(test)]" {
            if let Some(next) = lines.peek() {
                let n = next.trim_start();
                if n.starts_with("mod ")
                    || n.starts_with("pub mod ")
                    || n.starts_with("pub(crate) mod ")
                {
                    break;
                }
            }
        }
        kept.push_str(l);
        kept.push('\n');
    }
    kept
}

/// The modules of the crate whose root file is `root_file`, by path
/// (`""` for the root), following `mod` declarations.
fn modules(root_file: &Path) -> BTreeMap<String, Module> {
    let mut out = BTreeMap::new();
    let mut todo = vec![(String::new(), root_file.to_path_buf())];
    while let Some((name, file)) = todo.pop() {
        let src =
            std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let code = code_of(&src);
        // Where this module's children live.
        let stem = file.file_stem().unwrap().to_str().unwrap();
        let dir = if matches!(stem, "mod" | "lib" | "main") {
            file.parent().unwrap().to_path_buf()
        } else {
            file.parent().unwrap().join(stem)
        };
        for line in code.lines() {
            let t = line.trim();
            let t = t
                .strip_prefix("pub(crate) ")
                .or_else(|| t.strip_prefix("pub "))
                .unwrap_or(t);
            if let Some(rest) = t.strip_prefix("mod ") {
                if let Some(child) = rest.strip_suffix(';') {
                    let child = child.trim();
                    let path = if dir.join(format!("{child}.rs")).exists() {
                        dir.join(format!("{child}.rs"))
                    } else {
                        dir.join(child).join("mod.rs")
                    };
                    let full = if name.is_empty() {
                        child.to_string()
                    } else {
                        format!("{name}::{child}")
                    };
                    todo.push((full, path));
                }
            }
        }
        out.insert(name, Module { file, code });
    }
    out
}

fn ident_at(b: &[u8], mut i: usize) -> (String, usize) {
    let s = i;
    while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
        i += 1;
    }
    (String::from_utf8_lossy(&b[s..i]).into_owned(), i)
}

fn skip_ws(b: &[u8], mut i: usize) -> usize {
    while i < b.len() && b[i].is_ascii_whitespace() {
        i += 1;
    }
    i
}

/// The paths that start at `i` (just after `crate::` or the like): a plain
/// path, or a `{..}` group, expanded. Returns them and where parsing ended.
fn paths_at(b: &[u8], i: usize) -> (Vec<Vec<String>>, usize) {
    let mut i = skip_ws(b, i);
    if i < b.len() && b[i] == b'{' {
        let mut all = Vec::new();
        i += 1;
        loop {
            i = skip_ws(b, i);
            if i >= b.len() {
                break;
            }
            if b[i] == b'}' {
                i += 1;
                break;
            }
            if b[i] == b',' {
                i += 1;
                continue;
            }
            let (ps, j) = paths_at(b, i);
            all.extend(ps);
            // `as name` and the like: skip to the next separator.
            let mut j = j;
            while j < b.len() && b[j] != b',' && b[j] != b'}' {
                j += 1;
            }
            i = j;
        }
        return (all, i);
    }
    let (id, j) = ident_at(b, i);
    if id.is_empty() {
        return (vec![Vec::new()], i);
    }
    if b[j..].starts_with(b"::") {
        let (rest, k) = paths_at(b, j + 2);
        let out = rest
            .into_iter()
            .map(|mut r| {
                r.insert(0, id.clone());
                r
            })
            .collect();
        return (out, k);
    }
    (vec![vec![id]], j)
}

/// The longest prefix of `path` that names a module.
fn resolve(path: &[String], mods: &BTreeMap<String, Module>) -> String {
    for n in (1..=path.len()).rev() {
        let p = path[..n].join("::");
        if mods.contains_key(&p) {
            return p;
        }
    }
    String::new()
}

/// The crate root's re-exports: name -> the module it comes from.
fn root_exports(mods: &BTreeMap<String, Module>) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let b = mods[""].code.as_bytes();
    let code = &mods[""].code;
    for (at, _) in code.match_indices("pub use ") {
        let (ps, _) = paths_at(b, at + "pub use ".len());
        for p in ps {
            if let Some(name) = p.last() {
                out.insert(name.clone(), resolve(&p[..p.len() - 1], mods));
            }
        }
    }
    out
}

/// Every module-to-module edge of the crate.
fn edges(mods: &BTreeMap<String, Module>) -> Edges {
    let exports = root_exports(mods);
    let mut out = Edges::new();
    for (name, m) in mods {
        let b = m.code.as_bytes();
        let here: Vec<String> = if name.is_empty() {
            Vec::new()
        } else {
            name.split("::").map(str::to_string).collect()
        };
        // The module's children, as a path from it starts: `child::`.
        let prefix = if name.is_empty() {
            String::new()
        } else {
            format!("{name}::")
        };
        let child_paths: Vec<String> = mods
            .keys()
            .filter_map(|k| k.strip_prefix(prefix.as_str()))
            .filter(|c| !c.is_empty() && !c.contains("::"))
            .map(|c| format!("{c}::"))
            .collect();
        let mut i = 0;
        while i < b.len() {
            let prev_ok = i == 0
                || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_' || b[i - 1] == b':');
            let (base, skip) = if prev_ok && b[i..].starts_with(b"crate::") {
                (Some(Vec::new()), "crate::".len())
            } else if prev_ok && b[i..].starts_with(b"self::") {
                (Some(here.clone()), "self::".len())
            } else if prev_ok && b[i..].starts_with(b"super::") {
                let mut up = here.clone();
                let mut k = i;
                while b[k..].starts_with(b"super::") {
                    up.pop();
                    k += "super::".len();
                }
                (Some(up), k - i)
            } else if let Some(child) = child_paths
                .iter()
                .find(|c| prev_ok && b[i..].starts_with(c.as_bytes()))
            {
                // A path from a child module, as `mod.rs` dispatches.
                let mut p = here.clone();
                p.push(child.trim_end_matches("::").to_string());
                (Some(p), child.len())
            } else {
                (None, 1)
            };
            let Some(base) = base else {
                i += 1;
                continue;
            };
            let line = m.code[..i].matches('\n').count() + 1;
            let (paths, end) = paths_at(b, i + skip);
            for p in paths {
                let mut full = base.clone();
                full.extend(p);
                let mut target = resolve(&full, mods);
                if target.is_empty() && full.len() == 1 {
                    if let Some(t) = exports.get(&full[0]) {
                        target.clone_from(t);
                    }
                }
                if !target.is_empty() && target != *name {
                    out.entry((name.clone(), target))
                        .or_insert((m.file.clone(), line));
                }
            }
            i = end.max(i + 1);
        }
    }
    out
}

/// The cycles: strongly connected components of more than one module.
fn cycles(edges: &Edges) -> Vec<Vec<String>> {
    let mut adj: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (a, b) in edges.keys() {
        adj.entry(a).or_default().push(b);
        adj.entry(b).or_default();
    }
    // Kosaraju: the order of finishing, then the reversed graph.
    let mut order = Vec::new();
    let mut seen = BTreeSet::new();
    for &start in adj.keys() {
        if !seen.insert(start) {
            continue;
        }
        let mut stack = vec![(start, 0usize)];
        while let Some((n, k)) = stack.pop() {
            if let Some(&next) = adj[n].get(k) {
                stack.push((n, k + 1));
                if seen.insert(next) {
                    stack.push((next, 0));
                }
            } else {
                order.push(n);
            }
        }
    }
    let mut rev: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for (a, b) in edges.keys() {
        rev.entry(b).or_default().push(a);
    }
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for &n in order.iter().rev() {
        if done.contains(n) {
            continue;
        }
        let mut comp = Vec::new();
        let mut stack = vec![n];
        done.insert(n);
        while let Some(x) = stack.pop() {
            comp.push(x.to_string());
            for &y in rev.get(x).map(Vec::as_slice).unwrap_or(&[]) {
                if done.insert(y) {
                    stack.push(y);
                }
            }
        }
        if comp.len() > 1 {
            comp.sort();
            out.push(comp);
        }
    }
    out
}

fn report(crate_name: &str, edges: &Edges) -> String {
    let mut msg = String::new();
    for comp in cycles(edges) {
        msg.push_str(&format!(
            "{crate_name}: modules in a cycle: {}\n",
            comp.join(", ")
        ));
        for ((a, b), (file, line)) in edges {
            if comp.contains(a) && comp.contains(b) {
                msg.push_str(&format!("  {a} -> {b} ({}:{line})\n", file.display()));
            }
        }
    }
    msg
}

fn check(crate_name: &str, root_file: &Path, must_see: &[(&str, &str)]) {
    let mods = modules(root_file);
    let e = edges(&mods);
    for (a, b) in must_see {
        assert!(
            e.contains_key(&(a.to_string(), b.to_string())),
            "{crate_name}: the checker lost the edge {a} -> {b}: it no longer reads the sources"
        );
    }
    let msg = report(crate_name, &e);
    assert!(msg.is_empty(), "{msg}");
}

#[test]
fn shared_has_no_module_cycle() {
    check(
        "magloc-shared",
        &root().join("shared/src/lib.rs"),
        &[
            ("pipeline::locator", "format::weights"),
            ("format::weights", "pipeline::pathfilter"),
            ("transforms::rp", "error"),
            ("board::replay", "board::sensors::lsm6dsl"),
        ],
    );
}

#[test]
fn host_train_library_has_no_module_cycle() {
    check(
        "magloc-train",
        &root().join("host-train/src/lib.rs"),
        &[("inference", "model")],
    );
}

#[test]
fn the_cli_has_no_module_cycle() {
    check(
        "magloc (the binary)",
        &root().join("host-train/src/main.rs"),
        &[("cli", "cli::train")],
    );
}

#[test]
fn the_checker_finds_a_cycle_and_reads_groups_and_super() {
    let dir = tempfile::tempdir().unwrap();
    let w = |p: &str, s: &str| {
        let f = dir.path().join(p);
        std::fs::create_dir_all(f.parent().unwrap()).unwrap();
        std::fs::write(f, s).unwrap();
    };
    w("lib.rs", "pub mod a;\npub mod b;\npub use a::x::Thing;\n");
    w("a/mod.rs", "pub mod x;\npub mod y;\n");
    w(
        "a/x.rs",
        "use crate::{b::Other, a::y};\npub struct Thing;\n",
    );
    w(
        "a/y.rs",
        "// use crate::a::x; in a comment is no edge\nfn f() { let _ = \"crate::b\"; }\n",
    );
    w("b.rs", "pub struct Other;\nfn g() -> crate::Thing { crate::Thing }\n#[cfg(test)]\nmod tests { use crate::a::y; }\n");
    let mods = modules(&dir.path().join("lib.rs"));
    let e = edges(&mods);
    let keys: Vec<_> = e.keys().cloned().collect();
    let has = |a: &str, b: &str| keys.contains(&(a.to_string(), b.to_string()));
    assert!(has("a::x", "b") && has("a::x", "a::y"), "{keys:?}");
    assert!(has("b", "a::x"), "the root re-export resolves: {keys:?}");
    assert!(!has("a::y", "a::x"), "a comment is no edge: {keys:?}");
    assert!(!has("b", "a::y"), "the test module is no edge: {keys:?}");
    assert_eq!(cycles(&e), vec![vec!["a::x".to_string(), "b".to_string()]]);
    assert!(report("t", &e).contains("a::x -> b"));
}

/// Unsafe code is denied in every host crate and in magloc-shared, and
/// allowed in one place only: the M4F's SMLAD in `shared/src/nn/dsp.rs`.
#[test]
fn unsafe_code_is_allowed_in_the_dsp_module_only() {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                if !p.ends_with("target") && !p.ends_with("fuzz") {
                    walk(&p, out);
                }
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let root = magloc_tests::repo_root();
    let mut files = Vec::new();
    for d in ["shared", "host-train", "qemu", "tests"] {
        walk(&root.join(d), &mut files);
    }
    let needle = ["allow(", "unsafe_code)"].concat();
    let allowed: Vec<PathBuf> = files
        .into_iter()
        .filter(|p| std::fs::read_to_string(p).unwrap().contains(&needle))
        .map(|p| p.strip_prefix(&root).unwrap().to_path_buf())
        .collect();
    assert_eq!(allowed, vec![PathBuf::from("shared/src/nn/dsp.rs")]);
}
