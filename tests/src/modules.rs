//! The module graph of a crate, read from its sources, and its circles (docs/architecture.md, "The
//! layers inside a crate").
//!
//! A module `a` depends on `b` when `a`'s code (comments aside, its tests included) names a path
//! `crate::b...`, or `crate::X` where the crate root re-exports `X` from `b` (`pub use b::X`). A module
//! is a top-level file or folder of `src/`; what a folder's files name of each other stays inside it.
//! Doc links are not dependencies.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Each top-level module and the modules it depends on.
pub type Graph = BTreeMap<String, BTreeSet<String>>;

/// The text of Rust source `text` without its comments (line, block and doc comments); string
/// literals are kept whole, so a `//` inside one is not taken for a comment.
pub fn strip_comments(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i..].starts_with(b"/*") {
            let mut depth = 0usize;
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
                    i += 1;
                }
            }
        } else if b[i..].starts_with(b"'\"'") || b[i..].starts_with(b"'\\\"'") {
            // A quote as a character literal.
            let n = if b[i + 1] == b'\\' { 4 } else { 3 };
            out.push_str(&text[i..i + n]);
            i += n;
        } else if b[i..].starts_with(b"r#\"") {
            let start = i;
            i += 3;
            while i < b.len() && !b[i..].starts_with(b"\"#") {
                i += 1;
            }
            i = (i + 2).min(b.len());
            out.push_str(&text[start..i]);
        } else if b[i] == b'"' {
            let start = i;
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i = (i + 1).min(b.len());
            out.push_str(&text[start..i]);
        } else {
            let c = text[i..].chars().next().expect("inside the text");
            out.push(c);
            i += c.len_utf8();
        }
    }
    out
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The first names after each `crate::` in `code` (every top-level name of a `crate::{...}` group);
/// `$crate::` (a macro's path) is not the crate's own.
pub fn crate_paths(code: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        let own = !rest[..k].ends_with('$') && !rest[..k].chars().next_back().is_some_and(is_ident);
        rest = &rest[k + "crate::".len()..];
        if !own {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            names.extend(group_names(group));
        } else {
            let name: String = rest.chars().take_while(|c| is_ident(*c)).collect();
            if !name.is_empty() {
                names.push(name);
            }
        }
    }
    names
}

/// The top-level items of the group that `group` starts inside of (after its `{`), up to its `}`.
fn group_items(group: &str) -> Vec<&str> {
    let (mut items, mut depth, mut start) = (Vec::new(), 0usize, 0);
    for (i, c) in group.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => return items.into_iter().chain([&group[start..i]]).collect(),
            '}' => depth -= 1,
            ',' if depth == 0 => {
                items.push(&group[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    items.push(&group[start..]);
    items
}

/// The leading name of each top-level item of the group that `group` starts inside of.
fn group_names(group: &str) -> Vec<String> {
    group_items(group)
        .into_iter()
        .map(|item| item.trim_start().chars().take_while(|c| is_ident(*c)).collect::<String>())
        .filter(|name| !name.is_empty())
        .collect()
}

/// What the crate root (`root`, the text of `lib.rs` or `main.rs`) re-exports: item name to module.
pub fn root_reexports(root: &str) -> BTreeMap<String, String> {
    let mut map = BTreeMap::new();
    let code = strip_comments(root);
    let mut rest = code.as_str();
    while let Some(k) = rest.find("pub use ") {
        rest = &rest[k + "pub use ".len()..];
        let module: String = rest.chars().take_while(|c| is_ident(*c)).collect();
        let Some(after) = rest[module.len()..].strip_prefix("::") else { continue };
        let end = after.find(';').unwrap_or(after.len());
        let items = exported_names(&after[..end]);
        for item in items {
            map.insert(item, module.clone());
        }
    }
    map
}

/// The names a `use` tree (`X`, `a::X`, `X as Y`, `{X, a::{Y, Z}}`) brings into scope.
fn exported_names(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    if let Some(open) = tree.find('{') {
        return group_items(&tree[open + 1..]).into_iter().flat_map(exported_names).collect();
    }
    let name = match tree.split_once(" as ") {
        Some((_, alias)) => alias.trim(),
        None => tree.rsplit("::").next().unwrap_or_default().trim(),
    };
    if name.is_empty() || name == "*" || name == "self" { Vec::new() } else { vec![name.to_string()] }
}

/// The module graph of the crate whose source folder is `src` (`lib.rs` or `main.rs` is its root).
///
/// # Errors
/// A folder or file that cannot be read.
pub fn module_graph(src: &Path) -> std::io::Result<Graph> {
    let mut sources: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut root = String::new();
    for entry in std::fs::read_dir(src)? {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        if path.is_dir() {
            let mut files = Vec::new();
            rust_files(&path, &mut files)?;
            let texts = files.iter().map(std::fs::read_to_string).collect::<std::io::Result<Vec<_>>>()?;
            sources.entry(name).or_default().extend(texts);
        } else if let Some(module) = name.strip_suffix(".rs") {
            let text = std::fs::read_to_string(&path)?;
            if module == "lib" || module == "main" {
                root = text;
            } else {
                sources.entry(module.to_string()).or_default().push(text);
            }
        }
    }
    let reexports = root_reexports(&root);
    let mut graph = Graph::new();
    for (module, texts) in &sources {
        let mut deps = BTreeSet::new();
        for text in texts {
            for name in crate_paths(&strip_comments(text)) {
                let target = reexports.get(&name).cloned().unwrap_or(name);
                if &target != module && sources.contains_key(&target) {
                    deps.insert(target);
                }
            }
        }
        graph.insert(module.clone(), deps);
    }
    Ok(graph)
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            rust_files(&path, out)?;
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
    Ok(())
}

/// The circles of `graph`: its strongly connected components of more than one module (Tarjan), each
/// sorted, in sorted order. Empty when the modules form layers.
pub fn circles(graph: &Graph) -> Vec<Vec<String>> {
    struct Walk<'a> {
        graph: &'a Graph,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        found: Vec<Vec<String>>,
    }
    impl<'a> Walk<'a> {
        fn visit(&mut self, v: &'a str) {
            let i = self.index.len();
            self.index.insert(v, i);
            self.low.insert(v, i);
            self.stack.push(v);
            for w in self.graph.get(v).into_iter().flatten() {
                let w = w.as_str();
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let low = self.low[v].min(self.low[w]);
                    self.low.insert(v, low);
                } else if self.stack.contains(&w) {
                    let low = self.low[v].min(self.index[w]);
                    self.low.insert(v, low);
                }
            }
            if self.low[v] == self.index[v] {
                let mut component = Vec::new();
                while let Some(w) = self.stack.pop() {
                    component.push(w.to_string());
                    if w == v {
                        break;
                    }
                }
                if component.len() > 1 {
                    component.sort();
                    self.found.push(component);
                }
            }
        }
    }
    let mut walk = Walk { graph, index: BTreeMap::new(), low: BTreeMap::new(), stack: Vec::new(), found: Vec::new() };
    for v in graph.keys() {
        if !walk.index.contains_key(v.as_str()) {
            walk.visit(v);
        }
    }
    walk.found.sort();
    walk.found
}
