//! The layers inside each crate (docs/architecture.md, "The layers inside a crate"): no module of a
//! workspace crate depends on itself through others. The reader of the graph is checked first on
//! sources with a known graph, a circle included.

use std::path::Path;

use spacebot_tests::modules::{circles, crate_paths, module_graph, root_reexports, strip_comments};

#[test]
fn the_reader_finds_paths_groups_reexports_and_circles() {
    let code = strip_comments(
        "use crate::a::X; // crate::commented\n/* crate::block /* nested */ crate::still */\n\
         use crate::{b::{Y, Z}, c, D};\nlet s = \"crate::in_string\"; let q = '\"'; $crate::macro_path;\n\
         fn f() -> crate::e::T { my_crate::f() }",
    );
    assert_eq!(crate_paths(&code), ["a", "b", "c", "D", "in_string", "e"]);
    let reexports = root_reexports("pub mod a;\npub use a::{X, sub::{Y, V as U}};\npub use b::Z;\n// pub use c::W;");
    assert_eq!(reexports.get("X").map(String::as_str), Some("a"));
    assert_eq!(reexports.get("Y").map(String::as_str), Some("a"));
    assert_eq!(reexports.get("Z").map(String::as_str), Some("b"));
    assert_eq!(reexports.get("U").map(String::as_str), Some("a"));
    assert!(!reexports.contains_key("W") && !reexports.contains_key("V") && !reexports.contains_key("sub"));

    // A crate on disk: a -> b -> c -> a through a re-export, d alone; a folder module counts as one.
    let dir = std::env::temp_dir().join(format!("spacebot-module-graph-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("c")).unwrap();
    let write = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    write("lib.rs", "pub mod a;\npub mod b;\npub mod c;\npub mod d;\npub use c::Thing;\n");
    write("a.rs", "use crate::b::f;\n/// [`crate::d`] is a doc link only.\n");
    write("b.rs", "pub fn f() -> crate::Thing { todo!() }\n");
    write("c/mod.rs", "mod inner;\npub struct Thing;\n");
    write("c/inner.rs", "use crate::a;\nuse crate::c::Thing;\n");
    write("d.rs", "use crate::MAX;\n");
    let graph = module_graph(&dir).unwrap();
    assert_eq!(graph["a"].iter().collect::<Vec<_>>(), ["b"]);
    assert_eq!(graph["b"].iter().collect::<Vec<_>>(), ["c"]);
    assert_eq!(graph["c"].iter().collect::<Vec<_>>(), ["a"]);
    assert!(graph["d"].is_empty());
    assert_eq!(circles(&graph), vec![vec!["a".to_string(), "b".into(), "c".into()]]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_crate_of_the_workspace_has_an_import_circle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut crates: Vec<_> = std::fs::read_dir(root.join("crates")).unwrap().map(|e| e.unwrap().path()).collect();
    crates.extend(["xtask", "tests", "python"].map(|c| root.join(c)));
    crates.sort();
    let (mut read, mut found) = (0, Vec::new());
    for krate in crates {
        let src = krate.join("src");
        if !src.is_dir() {
            continue;
        }
        let graph = module_graph(&src).unwrap();
        read += graph.len();
        found.extend(circles(&graph).into_iter().map(|c| format!("{}: {c:?}", krate.display())));
    }
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
    // The reader saw the modules (a wrong path would pass vacuously).
    assert!(read > 40, "{read} modules read");
}
