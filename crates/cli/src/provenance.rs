//! Where a run's numbers come from: the commit and the CPU of every invocation that trained
//! part of it (`provenance.json` in the run's folder), so that a results file assembled from
//! runs of several invocations names each source.

use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::output::{read_json, write_json};

/// One invocation's share of a run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stint {
    /// `git describe --always --dirty` of the checkout the program ran from.
    pub commit: String,
    /// The CPU ([`cpu`]).
    pub cpu: String,
    /// Iterations done before this invocation.
    pub from_iteration: usize,
    /// Iterations done after it.
    pub to_iteration: usize,
}

/// The file of a run folder.
const FILE: &str = "provenance.json";

/// The stints recorded in `dir` (none for a run trained without provenance).
pub fn read(dir: &Path) -> Result<Vec<Stint>> {
    let path = dir.join(FILE);
    if path.exists() {
        read_json(&path)
    } else {
        Ok(Vec::new())
    }
}

/// Records that this invocation took the run in `dir` from `from` to `to` iterations.
pub fn record(dir: &Path, from: usize, to: usize) -> Result<()> {
    let mut stints = read(dir)?;
    stints.push(Stint {
        commit: commit(),
        cpu: cpu(),
        from_iteration: from,
        to_iteration: to,
    });
    write_json(&dir.join(FILE), &stints)
}

/// The CPU this runs on, in one line: model, logical cores and the SIMD level of the dense
/// kernels.
pub fn cpu() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".to_owned());
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let simd = match dense::Level::detected() {
        dense::Level::Avx512 => "AVX-512F",
        dense::Level::Avx2 => "AVX2 + FMA, no AVX-512",
        dense::Level::Scalar => "no AVX2",
    };
    format!("{model}, {cores} logical cores ({simd})")
}

/// The commit the program runs from (`git describe --always --dirty` in the working
/// directory), or why it is unknown.
pub fn commit() -> String {
    std::process::Command::new("git")
        .args(["describe", "--always", "--dirty", "--abbrev=12"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        .unwrap_or_else(|| "unknown (not run from a git checkout)".to_owned())
}
