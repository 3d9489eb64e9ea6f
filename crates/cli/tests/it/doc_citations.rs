//! Every document the repository cites exists in the repository: each `*.md` path named in the
//! sources, READMEs, configs and scripts resolves to a file (from the repository root or from the
//! citing file's folder or package), and each section cited after it (`docs/tasks.md §2.5`, `§4–5`) is a
//! heading of that file. A fresh clone's documentation can then be followed without any file from
//! outside it.

use std::path::{Path, PathBuf};

/// Folders never scanned: build output, version control, fuzzing state, data.
const SKIPPED_DIRS: &[&str] = &[
    "target",
    ".git",
    "corpus",
    "artifacts",
    "data",
    ".venv",
    "node_modules",
];

/// Generated files that are not documentation, and this file (its examples are not citations).
const SKIPPED_FILES: &[&str] = &["bindings.rs", "doc_citations.rs"];

/// Files the programs write (`pilqr compare`'s table, `pilqr compare-backends`' report, `make
/// reproduce`'s results): cited as outputs, not documents of the repository.
const OUTPUTS: &[&str] = &["table.md", "RESULTS.md", "compare-backends.md"];

/// Extensions (and file names) of the files whose citations are checked.
const SCANNED: &[&str] = &[
    "rs", "md", "toml", "sh", "py", "yml", "yaml", "Makefile", "run",
];

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repository root")
}

fn scanned_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if !SKIPPED_DIRS.contains(&name) {
                scanned_files(&path, out);
            }
        } else {
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or(name);
            if SCANNED.contains(&ext) && !SKIPPED_FILES.contains(&name) {
                out.push(path);
            }
        }
    }
}

/// The folder of the package `file` belongs to (its nearest ancestor with a `Cargo.toml`), from
/// which a crate's sources name its files.
fn package_dir(file: &Path) -> PathBuf {
    file.ancestors()
        .skip(1)
        .find(|d| d.join("Cargo.toml").is_file())
        .unwrap_or(file)
        .to_path_buf()
}

/// A document cited at `line` of a file: its path as written and the sections named after it.
#[derive(Debug)]
struct Citation {
    line: usize,
    path: String,
    sections: Vec<String>,
}

fn is_path_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/')
}

/// The `*.md` paths of one line (URLs left out) with the sections cited right after each.
fn citations_in(line_no: usize, line: &str) -> Vec<Citation> {
    let mut out = Vec::new();
    let chars: Vec<(usize, char)> = line.char_indices().collect();
    for (k, &(at, _)) in chars.iter().enumerate() {
        if !line[at..].starts_with(".md") {
            continue;
        }
        let end = at + 3;
        if line[end..]
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric())
        {
            continue; // `.mdx`, `.mdbook`, …
        }
        let mut s = k;
        while s > 0 && is_path_char(chars[s - 1].1) {
            s -= 1;
        }
        let start = chars[s].0;
        let path = &line[start..end];
        if path == ".md" || path.starts_with('.') && !path.starts_with("../") {
            continue; // the extension itself (`*.md`)
        }
        // The whitespace-delimited word around it: a URL is not a repository file.
        let word_start = line[..start]
            .rfind(char::is_whitespace)
            .map_or(0, |i| i + 1);
        if line[word_start..end].contains("://") || line[..start].ends_with('*') {
            continue;
        }
        if OUTPUTS
            .iter()
            .any(|o| path == *o || path.ends_with(&format!("/{o}")))
        {
            continue;
        }
        out.push(Citation {
            line: line_no,
            path: path.to_owned(),
            sections: sections_after(&line[end..]),
        });
    }
    out
}

/// The section numbers of a ` §2.5`, ` §4–5`, ` §0.2–0.3` or ` §0.6-4` right after a citation.
fn sections_after(rest: &str) -> Vec<String> {
    let rest = rest.trim_start_matches(['`', ')', ']', ',', ' ']);
    let Some(rest) = rest.strip_prefix('§') else {
        return Vec::new();
    };
    let spec: String = rest
        .chars()
        .take_while(|c| c.is_ascii_digit() || matches!(c, '.' | '–' | '-'))
        .collect();
    // `–` separates a range; `-` a numbered item of a section (`§0.6-4` is in §0.6).
    spec.split('–')
        .map(|s| {
            s.split('-')
                .next()
                .unwrap_or("")
                .trim_end_matches('.')
                .to_owned()
        })
        .filter(|s| !s.is_empty())
        .collect()
}

/// Whether `doc` has a heading numbered `section` (`## 2. …`, `### 2.5 …`; `2` is not `2.5`).
fn has_section(doc: &str, section: &str) -> bool {
    doc.lines().any(|l| {
        let title = l.trim_start_matches('#');
        let Some(rest) = title.trim_start().strip_prefix(section) else {
            return false;
        };
        let after_dot = rest.strip_prefix('.');
        title.len() < l.len()
            && (rest.starts_with(' ')
                || after_dot.is_some_and(|r| !r.starts_with(|c: char| c.is_ascii_digit())))
    })
}

#[test]
fn every_cited_document_and_section_exists_in_the_repository() {
    let root = repo_root();
    let mut files = Vec::new();
    scanned_files(&root, &mut files);
    assert!(
        files.len() > 50,
        "only {} files found under {}",
        files.len(),
        root.display()
    );
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap_or_default();
        let rel = file
            .strip_prefix(&root)
            .unwrap_or(file)
            .display()
            .to_string();
        for (i, line) in text.lines().enumerate() {
            for c in citations_in(i + 1, line) {
                checked += 1;
                let here = file.parent().unwrap_or(&root);
                let Some(target) = [
                    root.join(&c.path),
                    here.join(&c.path),
                    package_dir(file).join(&c.path),
                ]
                .into_iter()
                .find(|p| p.is_file()) else {
                    broken.push(format!("{rel}:{}: `{}` does not exist", c.line, c.path));
                    continue;
                };
                let doc = std::fs::read_to_string(&target).unwrap_or_default();
                for s in c.sections.iter().filter(|s| !has_section(&doc, s)) {
                    broken.push(format!(
                        "{rel}:{}: `{}` has no section §{s}",
                        c.line, c.path
                    ));
                }
            }
        }
    }
    eprintln!("{checked} citations checked in {} files", files.len());
    assert!(
        broken.is_empty(),
        "{} broken citations:\n{}",
        broken.len(),
        broken.join("\n")
    );
}

#[test]
fn the_citation_scanner_finds_paths_and_sections() {
    let c = citations_in(
        1,
        "see docs/tasks.md §2.4–2.5 and `README.md` §0.6-4, not https://x.org/a.md",
    );
    let found: Vec<_> = c
        .iter()
        .map(|c| (c.path.as_str(), c.sections.clone()))
        .collect();
    assert_eq!(
        found,
        [
            ("docs/tasks.md", vec!["2.4".to_owned(), "2.5".to_owned()]),
            ("README.md", vec!["0.6".to_owned()])
        ]
    );
    assert!(citations_in(1, "every *.md file").is_empty());
    let doc = "# T\n## 0. Conventions\n### 2.5 Initial TVLG\ntext 1.4 here\n";
    assert!(has_section(doc, "0") && has_section(doc, "2.5"));
    assert!(!has_section(doc, "2") && !has_section(doc, "1.4"));
}
