//! How a result was made: the `provenance` of summary.json and of an experiment's meta.json.
//!
//! ```json
//! "provenance": {"version": "0.1.0", "git_commit": "4f2c...", "scene": "scenes/osc.toml",
//!   "scene_sha256": "9a1b...", "overrides": ["spring.0.ks=1e6"],
//!   "options": {"integrator": "rk4", "dt": 0.01, ...},
//!   "machine": {"cores": 8, "cpu_model": "AMD EPYC ...", "os": "linux", "arch": "x86_64"}}
//! ```
//! `git_commit` is the commit the binary was built from (`git rev-parse HEAD` in `build.rs`; null
//! when built outside a git checkout). `scene_sha256` is the SHA-256 of the scene file's bytes (null
//! for a built-in scene). An experiment's meta.json adds `experiment` and `experiment_sha256`.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

/// The record of how a result was made.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Provenance {
    /// the stiffbench version
    pub version: String,
    /// the git commit the binary was built from, null outside a checkout
    pub git_commit: Option<String>,
    /// the scene file as named (`builtin:NAME` for a built-in scene)
    pub scene: String,
    /// SHA-256 (hex) of the scene file, null for a built-in scene
    pub scene_sha256: Option<String>,
    /// the experiment file as named (experiments only)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<String>,
    /// SHA-256 (hex) of the experiment file's text (experiments only)
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment_sha256: Option<String>,
    /// the `--set` overrides, in order
    pub overrides: Vec<String>,
    /// every option that shaped the run
    pub options: BTreeMap<String, Value>,
    /// where it ran
    pub machine: Machine,
}

/// The machine a result was computed on.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Machine {
    /// logical cores available
    pub cores: usize,
    /// the CPU model (`model name` of /proc/cpuinfo), null when unknown
    pub cpu_model: Option<String>,
    /// operating system
    pub os: String,
    /// architecture
    pub arch: String,
}

/// The commit the binary was built from (set by build.rs), if any.
pub fn git_commit() -> Option<String> {
    option_env!("STIFFBENCH_GIT_COMMIT")
        .filter(|s| !s.is_empty())
        .map(str::to_string)
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of the file at `path`, or `None` when it cannot be read (a built-in scene).
pub fn sha256_file(path: &Path) -> Option<String> {
    std::fs::read(path).ok().map(|b| sha256_hex(&b))
}

/// This machine: cores and CPU model.
pub fn machine() -> Machine {
    let cpu_model = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    });
    Machine {
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        cpu_model,
        os: std::env::consts::OS.to_string(),
        arch: std::env::consts::ARCH.to_string(),
    }
}

impl Provenance {
    /// The provenance of a result computed from the scene file `scene` with `overrides` and
    /// `options`, on this machine by this binary.
    pub fn new(scene: &Path, overrides: &[String], options: BTreeMap<String, Value>) -> Provenance {
        Provenance {
            version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: git_commit(),
            scene: scene.display().to_string(),
            scene_sha256: sha256_file(scene),
            experiment: None,
            experiment_sha256: None,
            overrides: overrides.to_vec(),
            options,
            machine: machine(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_abc_is_the_fips_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn machine_has_cores() {
        assert!(machine().cores >= 1);
    }
}
