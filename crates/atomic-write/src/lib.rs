//! # atomic-write — a file written whole or not at all
//!
//! [`write_atomic`] writes the bytes to a temporary file in the target's folder (made by
//! `tempfile`, so concurrent writers never share one), syncs it, renames it over the target and
//! syncs the folder, so that after a crash or a power loss the target holds its old contents or
//! the new ones, never a part. On failure the temporary file is removed and the target is left as
//! it was. Every file a run of the `pilqr` program writes (checkpoints, logs, policies, figures)
//! goes through it.
//!
//! ```
//! # fn main() -> std::io::Result<()> {
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("policy.json");
//! atomic_write::write_atomic(&path, b"{}")?;
//! assert_eq!(std::fs::read(&path)?, b"{}");
//! # Ok(())
//! # }
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically (see the crate docs). The error names the step that
/// failed: creating the temporary file, writing and syncing it, renaming it, syncing the folder.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} names no file", path.display()),
        )
    })?;
    let step = |what: &str, e: std::io::Error| {
        std::io::Error::new(e.kind(), format!("{what} for {}: {e}", path.display()))
    };
    let mut prefix = name.to_owned();
    prefix.push(".");
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| step("creating a temporary file", e))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .map_err(|e| step(&format!("writing {}", tmp.path().display()), e))?;
    tmp.persist(path)
        .map_err(|e| step("renaming the temporary file", e.error))?;
    sync_folder(dir).map_err(|e| step(&format!("syncing {}", dir.display()), e))
}

/// Syncs a folder's entries (the rename) to disk, where the platform allows opening a folder.
fn sync_folder(dir: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        std::fs::File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_whole_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap(); // ok: unit test
        let path = dir.path().join("a.json");
        write_atomic(&path, b"first").unwrap(); // ok: unit test
        write_atomic(&path, b"second, longer").unwrap(); // ok: unit test
        assert_eq!(std::fs::read(&path).unwrap(), b"second, longer"); // ok: unit test
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap() // ok: unit test
            .map(|e| e.unwrap().file_name()) // ok: unit test
            .collect();
        assert_eq!(names, ["a.json"]);
    }

    #[test]
    fn a_failure_names_the_step_and_keeps_the_target() {
        let dir = tempfile::tempdir().unwrap(); // ok: unit test
        let missing = dir.path().join("no such folder").join("a.json");
        let e = write_atomic(&missing, b"x").unwrap_err();
        assert!(e.to_string().contains("creating a temporary file"), "{e}");
        // A folder in the target's place: the rename fails, the folder stays, no temporary
        // file is left.
        let target = dir.path().join("b");
        std::fs::create_dir(target.join("")).unwrap(); // ok: unit test
        std::fs::write(target.join("inside"), b"kept").unwrap(); // ok: unit test
        let e = write_atomic(&target, b"x").unwrap_err();
        assert!(e.to_string().contains("renaming"), "{e}");
        assert_eq!(std::fs::read(target.join("inside")).unwrap(), b"kept"); // ok: unit test
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1); // ok: unit test
        assert!(write_atomic(Path::new("/"), b"x").is_err());
    }
}
