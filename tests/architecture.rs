//! docs/architecture.md's crate table against the Cargo.toml files: every workspace crate is
//! in it, at its folder, with exactly its gcnloc dependencies; and the crates the table says
//! link no OpenCV do not, through any path.

use gcnloc_tests::repo;
use std::collections::{BTreeMap, BTreeSet};

/// A crate's name and its normal gcnloc dependencies, read from its Cargo.toml, and whether
/// it names opencv there.
fn manifest(folder: &str) -> (String, BTreeSet<String>, bool) {
    let path = repo().join(folder).join("Cargo.toml");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (mut name, mut deps, mut opencv, mut section) = (String::new(), BTreeSet::new(), false, "");
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            section = match line {
                "[package]" => "package",
                "[dependencies]" => "dependencies",
                _ => "",
            };
            continue;
        }
        let key = line.split(['=', '.', ' ']).next().unwrap_or("");
        match section {
            "package" if key == "name" => {
                name = line.split('"').nth(1).unwrap_or("").to_string();
            }
            "dependencies" if key.starts_with("gcnloc-") => {
                deps.insert(key.to_string());
            }
            "dependencies" if key == "opencv" => opencv = true,
            _ => {}
        }
    }
    (name, deps, opencv)
}

/// The workspace's members, from the root Cargo.toml.
fn members() -> Vec<String> {
    let text = std::fs::read_to_string(repo().join("Cargo.toml")).unwrap();
    let list = text
        .split("members = [")
        .nth(1)
        .unwrap()
        .split(']')
        .next()
        .unwrap();
    list.split(',')
        .map(|m| m.trim().trim_matches('"').to_string())
        .filter(|m| !m.is_empty() && m != "tests")
        .collect()
}

/// The table's rows: crate → (folder, dependencies).
fn table() -> BTreeMap<String, (String, BTreeSet<String>)> {
    let doc = std::fs::read_to_string(repo().join("docs/architecture.md")).unwrap();
    let start = doc
        .find("<!-- crates:")
        .expect("docs/architecture.md has its crate table");
    let ticked = |cell: &str| -> Vec<String> {
        cell.split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect()
    };
    doc[start..]
        .lines()
        .skip(3)
        .take_while(|l| l.starts_with('|'))
        .map(|row| {
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let name = ticked(cells[1]).remove(0);
            let folder = ticked(cells[2]).remove(0).trim_end_matches('/').to_string();
            (name, (folder, ticked(cells[3]).into_iter().collect()))
        })
        .collect()
}

#[test]
fn the_crate_table_is_the_cargo_manifests() {
    let table = table();
    let mut seen = BTreeSet::new();
    for folder in members() {
        let (name, deps, _) = manifest(&folder);
        let (doc_folder, doc_deps) = table.get(&name).unwrap_or_else(|| {
            panic!("{name} ({folder}) is not in docs/architecture.md's crate table")
        });
        assert_eq!(doc_folder, &folder, "{name}'s folder");
        assert_eq!(
            doc_deps, &deps,
            "{name}'s gcnloc dependencies (its Cargo.toml)"
        );
        seen.insert(name);
    }
    let extra: Vec<_> = table.keys().filter(|k| !seen.contains(*k)).collect();
    assert!(
        extra.is_empty(),
        "crates in the table but not the workspace: {extra:?}"
    );
}

/// The tree says what runs and what is reused: every crate is a process under `services/`
/// or a library under `shared/`; no process depends on another process, and the launcher on
/// none (what two processes share, or what the launcher needs of one, is a library's or the
/// contract's).
#[test]
fn processes_and_libraries_are_apart_and_no_process_depends_on_another() {
    let mut processes = BTreeSet::new();
    let mut crates = BTreeMap::new();
    for folder in members() {
        let (name, deps, _) = manifest(&folder);
        assert!(
            folder.starts_with("services/") || folder.starts_with("shared/"),
            "{name} ({folder}) is neither a process under services/ nor a library under shared/"
        );
        // A process is a binary: services/<name>/src/main.rs.
        let binary = repo().join(&folder).join("src/main.rs").is_file();
        assert_eq!(
            binary,
            folder.starts_with("services/"),
            "{name} ({folder}): processes and only processes live in services/"
        );
        if binary {
            processes.insert(name.clone());
        }
        crates.insert(name, deps);
    }
    for (name, deps) in &crates {
        let on: Vec<_> = deps.iter().filter(|d| processes.contains(*d)).collect();
        if processes.contains(name) || name == "gcnloc-launcher" {
            assert!(on.is_empty(), "{name} depends on the processes {on:?}");
        }
    }
    assert!(
        processes.len() >= 10 && processes.contains("gcnloc"),
        "{processes:?}"
    );
}

#[test]
fn the_core_and_the_services_that_need_no_images_link_no_opencv() {
    let crates: BTreeMap<String, (BTreeSet<String>, bool)> = members()
        .iter()
        .map(|f| {
            let (name, deps, opencv) = manifest(f);
            (name, (deps, opencv))
        })
        .collect();
    // Whether `name` reaches opencv through its gcnloc dependencies.
    fn links(name: &str, crates: &BTreeMap<String, (BTreeSet<String>, bool)>) -> bool {
        let (deps, opencv) = &crates[name];
        *opencv || deps.iter().any(|d| links(d, crates))
    }
    // The source links OpenCV since it reads cameras and videos (videoio); the core, the
    // services after the teacher and the supervisor do not.
    for name in [
        "gcnloc-truth",
        "gcnloc-contract",
        "gcnloc-transport",
        "gcnloc-graph",
        "gcnloc-gcn",
        "gcnloc-bridge",
        "gcnloc-launcher",
    ] {
        assert!(!links(name, &crates), "{name} links OpenCV");
    }
    // Nor clap, but for the command-line feature the services turn on.
    for folder in ["shared/truth", "shared/transport"] {
        let text = std::fs::read_to_string(repo().join(folder).join("Cargo.toml")).unwrap();
        let clap = text.lines().find(|l| l.starts_with("clap"));
        assert!(
            clap.is_some_and(|l| l.contains("optional = true"))
                && text.contains("cli = [\"dep:clap\"]"),
            "{folder}'s clap is optional, behind the cli feature: {clap:?}"
        );
    }
    let contract = std::fs::read_to_string(repo().join("shared/contract/Cargo.toml")).unwrap();
    assert!(!contract.contains("clap"), "the contract names clap");
    // And the check can see it: the filters do.
    assert!(links("gcnloc-canny", &crates) && links("gcnloc-offline", &crates));
}

/// The core is three crates by job, each over the one below: the ground truth (datasets,
/// places: files in, no shared memory), the contract (message layouts, topics, dataflow: plain
/// data over the ground truth) and the transport (iceoryx2 ports and the service runtime, over
/// the contract). Each names only the outside crates its job needs.
#[test]
fn the_core_is_ground_truth_contract_and_transport_each_with_its_job_s_dependencies() {
    // A crate's [dependencies] keys, outside crates included.
    let dependencies = |folder: &str| -> BTreeSet<String> {
        let text = std::fs::read_to_string(repo().join(folder).join("Cargo.toml")).unwrap();
        let section = text.split("[dependencies]").nth(1).unwrap_or("");
        let section = section.split("\n[").next().unwrap_or("");
        section
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .filter_map(|l| l.split(['=', '.', ' ']).next().map(str::to_string))
            .collect()
    };
    let truth = dependencies("shared/truth");
    let contract = dependencies("shared/contract");
    let transport = dependencies("shared/transport");
    assert!(
        !truth.iter().any(|d| d.starts_with("gcnloc-")),
        "the ground truth depends on {truth:?}"
    );
    assert!(
        contract.contains("gcnloc-truth") && !contract.contains("gcnloc-transport"),
        "the contract depends on {contract:?}"
    );
    assert!(
        transport.contains("gcnloc-contract") && !transport.contains("gcnloc-truth"),
        "the transport depends on {transport:?}"
    );
    // Shared memory is the transport's (the contract only marks its header a zero-copy
    // type); decoding images and reading bags is the ground truth's.
    for (folder, deps, never) in [
        (
            "shared/truth",
            &truth,
            &["iceoryx2", "bincode", "serde_json", "libc"][..],
        ),
        (
            "shared/contract",
            &contract,
            &["image", "rusqlite", "libc", "clap"][..],
        ),
        (
            "shared/transport",
            &transport,
            &["image", "rusqlite", "mcap", "bincode"][..],
        ),
    ] {
        let wrong: Vec<_> = never.iter().filter(|d| deps.contains(**d)).collect();
        assert!(wrong.is_empty(), "{folder} depends on {wrong:?}");
    }
}

/// docs/architecture.md's "How a service is written" shows the canny service's `run` and
/// `edges` as they are in services/canny/src/main.rs: the example cannot drift from code
/// that compiles.
#[test]
fn the_service_example_is_the_canny_service_s_code() {
    let doc = std::fs::read_to_string(repo().join("docs/architecture.md")).unwrap();
    let section = &doc[doc
        .find("## How a service is written")
        .expect("the section")..];
    let block = section
        .split("```rust\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("a rust block in the section");
    let main = std::fs::read_to_string(repo().join("services/canny/src/main.rs")).unwrap();
    assert!(
        block.contains("fn run(") && block.contains("fn edges("),
        "{block}"
    );
    assert!(
        main.contains(block),
        "docs/architecture.md's example is not services/canny/src/main.rs's code:\n{block}"
    );
}

/// Every test a doc names with its file (`` `name` (tests/file.rs) ``) is a test of that file:
/// a reader who looks for it finds it.
#[test]
fn the_tests_the_docs_name_exist() {
    let mut named = 0;
    for entry in std::fs::read_dir(repo().join("docs")).unwrap().flatten() {
        let path = entry.path();
        if path.extension().is_none_or(|x| x != "md") {
            continue;
        }
        let doc = std::fs::read_to_string(&path).unwrap();
        // Each "(tests/<file>.rs)" and the backticked name just before it.
        for (at, _) in doc.match_indices("(tests/") {
            let file = &doc[at + 1..];
            let Some(end) = file.find(".rs)") else {
                continue;
            };
            let file = &file[..end + 3];
            let before = doc[..at].trim_end();
            let Some(name) = before.strip_suffix('`').and_then(|b| b.rsplit('`').next()) else {
                continue;
            };
            if name.contains(' ') || !name.contains('_') {
                continue;
            }
            let tests = std::fs::read_to_string(repo().join(file))
                .unwrap_or_else(|e| panic!("{}: names {file}: {e}", path.display()));
            assert!(
                tests.contains(&format!("fn {name}(")),
                "{} names the test {name} in {file}, which has no such test",
                path.display()
            );
            named += 1;
        }
    }
    assert!(named > 0, "no doc names a test with its file");
}

/// Every file or folder of the repository a doc names (a backticked path or a link under one
/// of the top-level folders, a doc's link to another doc) exists: a move that leaves a doc
/// pointing at nothing fails here. Paths with a placeholder (`services/<name>/`, `{fold}`,
/// `*`) are patterns, and a file the doc tells you to create ("one new file, `…`") is not yet.
#[test]
fn every_path_the_docs_name_exists() {
    const TOPS: [&str; 10] = [
        "pipelines/",
        "deploy/",
        "scripts/",
        "tests/",
        "services/",
        "shared/",
        "docs/",
        "models/",
        "clients/",
        "data/",
    ];
    let mut docs: Vec<std::path::PathBuf> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.extend(
        ["README.md", "clients/python/README.md", "data/README.md"].map(|f| repo().join(f)),
    );
    let (mut named, mut missing) = (0, Vec::new());
    for doc in &docs {
        let text = std::fs::read_to_string(doc).unwrap();
        let in_docs = doc.parent().is_some_and(|d| d.ends_with("docs"));
        // `path` spans and ](target) links.
        let ticked = text.split('`').skip(1).step_by(2);
        let linked = text.split("](").skip(1).filter_map(|s| s.split(')').next());
        for (span, link) in ticked.map(|s| (s, false)).chain(linked.map(|s| (s, true))) {
            if span.contains(char::is_whitespace) || span.contains("://") {
                continue;
            }
            let path = span.split(['#', ':']).next().unwrap_or_default();
            let path = path.trim_end_matches([',', '.']);
            if ["<", "*", "{", "…", "$", "|"]
                .iter()
                .any(|c| path.contains(c))
            {
                continue;
            }
            let file = if TOPS.iter().any(|t| path.starts_with(t)) {
                repo().join(path)
            } else if link && in_docs && (path.ends_with(".md") || path.ends_with(".svg")) {
                repo().join("docs").join(path)
            } else {
                continue;
            };
            let at = text.find(span).unwrap_or(0);
            let mut from = at.saturating_sub(40);
            while !text.is_char_boundary(from) {
                from -= 1;
            }
            let before = &text[from..at];
            if before.contains("new file") {
                continue;
            }
            named += 1;
            if !file.exists() {
                missing.push(format!("{}: {span}", doc.display()));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs name paths that do not exist:\n{}",
        missing.join("\n")
    );
    assert!(named > 100, "only {named} paths found in the docs");
}

/// The launcher's types live in modules of their own: its `lib.rs` declares modules and
/// re-exports, and defines nothing another module could reach back up for.
#[test]
fn the_launcher_s_lib_rs_defines_nothing() {
    let lib = std::fs::read_to_string(repo().join("shared/launcher/src/lib.rs")).unwrap();
    let items: Vec<&str> = lib
        .lines()
        .filter(|l| !l.starts_with("//") && !l.trim().is_empty())
        .filter(|l| {
            let l = l.trim_start_matches("pub ");
            !(l.starts_with("mod ") || l.starts_with("use ") || l.starts_with("pub use "))
        })
        .collect();
    assert!(
        items.is_empty(),
        "shared/launcher/src/lib.rs defines {items:#?}"
    );
}

/// The `gcnloc` command's crate is its commands: no command module reaches into another
/// command's or into main.rs (the dispatcher). They share only the error type (`error.rs`)
/// and the JSON printer of `tools/mod.rs`; `replay` and `replay_bag` are one command's two
/// files (a recording, a bag).
#[test]
fn no_command_module_imports_another() {
    let root = repo().join("services/gcnloc/src");
    let mut files = vec![];
    for dir in [root.clone(), root.join("tools")] {
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    let allowed = [
        "crate::error",
        "super::print_json",
        "super::replay",
        "super::replay_bag",
        "super::*",
    ];
    let mut reaches = Vec::new();
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy();
        if name == "main.rs" || (name == "mod.rs") {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        for line in text.lines().map(str::trim_start) {
            if line.starts_with("//") {
                continue;
            }
            for start in ["crate::", "super::"] {
                for (at, _) in line.match_indices(start) {
                    let path: String = line[at..]
                        .chars()
                        .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':' || *c == '*')
                        .collect();
                    let path = path.trim_end_matches(':');
                    if !allowed
                        .iter()
                        .any(|a| path == *a || path.starts_with(&format!("{a}::")))
                    {
                        reaches.push(format!("{}: {path}", f.display()));
                    }
                }
            }
        }
    }
    assert!(
        reaches.is_empty(),
        "command modules reaching into others:\n{}",
        reaches.join("\n")
    );
    assert!(files.len() > 10, "{files:?}");
}

/// The modules of each crate (and of the default student's folder) read each other without a
/// loop: for every file, the sibling modules its code names (`crate::<module>`, or
/// `super::<module>` inside a folder), tests left out, form no cycle.
#[test]
fn no_crate_s_modules_read_each_other_in_a_loop() {
    fn modules(folder: &std::path::Path, prefix: &str) -> BTreeMap<String, BTreeSet<String>> {
        let files: BTreeMap<String, String> = std::fs::read_dir(folder)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "rs"))
            .map(|p| {
                let text = std::fs::read_to_string(&p).unwrap();
                // Its code: not the tests at its end, not comments.
                let code = text
                    .split("#[cfg(test)]\nmod tests")
                    .next()
                    .unwrap_or_default();
                let code: String = code
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .collect::<Vec<_>>()
                    .join("\n");
                (p.file_stem().unwrap().to_string_lossy().into_owned(), code)
            })
            .collect();
        files
            .iter()
            .map(|(name, code)| {
                let named: BTreeSet<String> = code
                    .match_indices(prefix)
                    .map(|(at, _)| {
                        code[at + prefix.len()..]
                            .chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect::<String>()
                    })
                    .filter(|m| m != name && files.contains_key(m))
                    .collect();
                (name.clone(), named)
            })
            .collect()
    }
    fn a_loop(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
        fn visit(
            at: &str,
            graph: &BTreeMap<String, BTreeSet<String>>,
            path: &mut Vec<String>,
            done: &mut BTreeSet<String>,
        ) -> Option<Vec<String>> {
            if let Some(i) = path.iter().position(|p| p == at) {
                let mut cycle = path[i..].to_vec();
                cycle.push(at.to_string());
                return Some(cycle);
            }
            if !done.insert(at.to_string()) {
                return None;
            }
            path.push(at.to_string());
            for next in &graph[at] {
                if let Some(c) = visit(next, graph, path, done) {
                    return Some(c);
                }
            }
            path.pop();
            None
        }
        let mut done = BTreeSet::new();
        graph
            .keys()
            .find_map(|m| visit(m, graph, &mut Vec::new(), &mut done))
    }
    let mut folders: Vec<(std::path::PathBuf, &str)> = members()
        .iter()
        .map(|m| (repo().join(m).join("src"), "crate::"))
        .collect();
    folders.push((repo().join("services/gcn/src/aligned"), "super::"));
    for (folder, prefix) in &folders {
        let graph = modules(folder, prefix);
        if let Some(cycle) = a_loop(&graph) {
            panic!(
                "{}: its modules read each other in a loop: {}",
                folder.display(),
                cycle.join(" → ")
            );
        }
    }
    assert!(folders.len() > 15, "{folders:?}");
}

/// The `gcnloc` command's own source is its commands (issue 41): at most 4,000 lines, what
/// is not a command (the benchmarks, eval's driver, the launcher's accounting, the viewer's
/// expectation) in the libraries; and no product code keeps a table of programs or leaks
/// memory to make one.
#[test]
fn the_gcnloc_command_is_its_commands() {
    let mut files = vec![];
    rust_files(&repo().join("services/gcnloc/src"), &mut files);
    let lines: usize = files
        .iter()
        .map(|f| std::fs::read_to_string(f).unwrap().lines().count())
        .sum();
    assert!(files.len() > 10, "{files:?}");
    assert!(
        lines <= 4_000,
        "services/gcnloc/src has {lines} lines (at most 4,000: move what is not a command into a library)"
    );
    let mut product = vec![];
    for top in ["services", "shared"] {
        rust_files(&repo().join(top), &mut product);
    }
    let found: Vec<String> = product
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            ["KINDS", "Box::leak"]
                .into_iter()
                .filter(|w| text.contains(w))
                .map(|w| format!("{}: {w}", f.display()))
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(found.is_empty(), "{found:?}");
}

/// Every `.rs` file under `folder` (recursively), relative to the repository.
fn rust_files(folder: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(folder).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// One way to fail: whose fault an error is (bad input, exit 2; failed, exit 1) is decided by
/// `gcnloc_contract::fail` — an operation's error type classifies itself, a process or command
/// ends with the one `Failure` — and only the two places that end a process (a service's
/// `exit_with`, the command's `error::exit`) turn it into an exit code. No crate keeps an
/// error type of its own for that (the command's `CommandError`, the engine's `Failed`
/// marker, the transport's `Failure` enum are gone).
#[test]
fn an_error_s_exit_code_is_decided_in_one_place() {
    let mut files = vec![];
    for top in ["services", "shared"] {
        rust_files(&repo().join(top), &mut files);
    }
    let code_of = |f: &std::path::Path| {
        f.strip_prefix(repo())
            .unwrap()
            .to_string_lossy()
            .into_owned()
    };
    let mut wrong = vec![];
    for f in &files {
        let path = code_of(f);
        if path.contains("/tests/") {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim_start();
            if line.starts_with("//") {
                continue;
            }
            let mapping =
                line.contains("EXIT_BAD_INPUT as u8") && path != "shared/contract/src/fail.rs";
            let ending = line.contains("ExitCode::from(e.exit_code())")
                || line.contains("ExitCode::from(f.exit_code())");
            let ends_here = ending
                && ![
                    "shared/transport/src/service.rs",
                    "services/gcnloc/src/error.rs",
                ]
                .contains(&path.as_str());
            let own_type = line.contains("enum CommandError")
                || line.contains("struct Failed")
                || line.contains("enum Failure");
            if mapping || ends_here || own_type {
                wrong.push(format!("{path}:{}: {line}", n + 1));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "exit codes decided outside gcnloc_contract::fail:\n{}",
        wrong.join("\n")
    );
    let fail = std::fs::read_to_string(repo().join("shared/contract/src/fail.rs")).unwrap();
    assert!(fail.contains("pub trait Classify") && fail.contains("pub struct Failure"));
}

/// No clap types below the CLI: the libraries the `gcnloc` command is made of (the offline
/// engine, the launcher, the ground truth) take plain structs, with clap's derives only behind
/// their `cli` feature (clap an optional dependency that the feature turns on), so a library
/// user builds them without clap's types in their API. scripts/test.sh compile-checks the
/// launcher and the core without the feature; the offline engine, whose check would generate
/// OpenCV's bindings a second time (61 s on 2 cores), is held to it here.
#[test]
fn the_libraries_under_the_command_take_no_clap_types_without_their_cli_feature() {
    let mut wrong = vec![];
    for lib in ["shared/offline", "shared/launcher", "shared/truth"] {
        let manifest = std::fs::read_to_string(repo().join(lib).join("Cargo.toml")).unwrap();
        let optional = manifest
            .lines()
            .any(|l| l.starts_with("clap = ") && l.contains("optional = true"));
        let feature = manifest
            .lines()
            .any(|l| l.starts_with("cli = ") && l.contains("\"dep:clap\""));
        if !(optional && feature) {
            wrong.push(format!(
                "{lib}/Cargo.toml: clap is not an optional dependency behind `cli = [\"dep:clap\"]`"
            ));
        }
        let mut files = vec![];
        rust_files(&repo().join(lib).join("src"), &mut files);
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            for (n, line) in text.lines().enumerate() {
                let code = line.trim_start();
                // clap by name, or one of its derives' attributes (which without the derive
                // would not compile).
                let clap_attribute = ["#[arg(", "#[command(", "#[value(", "#[group("]
                    .iter()
                    .any(|a| code.starts_with(a));
                if code.starts_with("//") || !(code.contains("clap") || clap_attribute) {
                    continue;
                }
                let gated = code.starts_with("#[cfg_attr(feature = \"cli\"")
                    || code.starts_with("#[cfg(feature = \"cli\")]");
                // A gated item's own line (`#[cfg(feature = "cli")]` above it).
                let under_gate = n > 0
                    && text.lines().nth(n - 1).is_some_and(|above| {
                        above.trim_start().starts_with("#[cfg(feature = \"cli\")]")
                    });
                if !gated && !under_gate {
                    wrong.push(format!(
                        "{}:{}: {}",
                        f.strip_prefix(repo()).unwrap().display(),
                        n + 1,
                        code
                    ));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "clap outside the `cli` feature:\n{}",
        wrong.join("\n")
    );
}
