//! The README's quick-start commands, run as written (with `runs/` inside a temporary folder), so
//! they cannot rot.

use std::path::Path;
use std::process::Command;

#[test]
fn readme_quick_start_commands_work() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md"))
            .unwrap();
    let block = readme
        .split("<!-- quick-start -->")
        .nth(1)
        .and_then(|rest| rest.split("<!-- /quick-start -->").next())
        .expect("README has a quick-start block");
    let root = std::env::temp_dir().join(format!("pilqr-readme-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let mut ran = 0;
    for line in block
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("```"))
    {
        let (command, redirect) = match line.split_once(" > ") {
            Some((c, f)) => (c, Some(f.trim())),
            None => (line, None),
        };
        let words: Vec<&str> = command.split_whitespace().collect();
        match words[0] {
            "mkdir" => {
                assert_eq!(words[1], "-p");
                std::fs::create_dir_all(root.join(words[2])).unwrap();
            }
            "pilqr" => {
                let args: Vec<String> = words[1..]
                    .iter()
                    .map(|w| {
                        if w.starts_with("runs/") {
                            root.join(w).display().to_string()
                        } else {
                            (*w).to_owned()
                        }
                    })
                    .collect();
                let out = Command::new(env!("CARGO_BIN_EXE_pilqr"))
                    .args(&args)
                    .output()
                    .unwrap();
                assert!(
                    out.status.success(),
                    "`{line}` failed:\n{}\n{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
                if let Some(file) = redirect {
                    std::fs::write(root.join(file), &out.stdout).unwrap();
                }
                ran += 1;
            }
            other => panic!("the quick start uses `{other}`: teach this test about it"),
        }
    }
    assert!(ran >= 5, "only {ran} pilqr commands in the quick start");
    assert!(root.join("runs/quick/states.json").exists());
    assert!(root.join("runs/quick-compare/table.md").exists());
}
