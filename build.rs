//! Records the git commit the binary is built from (`STIFFBENCH_GIT_COMMIT`, empty outside a git
//! checkout) for the provenance of results. Never fails the build: without git or without .git
//! the commit is simply unknown.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git").arg("-C").arg(dir).args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into()));
    // only a checkout of this package itself, not an enclosing repository
    let top = git(&dir, &["rev-parse", "--show-toplevel"]).map(PathBuf::from);
    let ours = match (top.and_then(|t| t.canonicalize().ok()), dir.canonicalize().ok()) {
        (Some(t), Some(d)) => t == d,
        _ => false,
    };
    let commit = if ours {
        git(&dir, &["rev-parse", "HEAD"])
    } else {
        None
    };
    if ours {
        let abs = |p: String| {
            let p = PathBuf::from(p);
            if p.is_absolute() {
                p
            } else {
                dir.join(p)
            }
        };
        let git_dir = git(&dir, &["rev-parse", "--git-dir"]).map(abs);
        let common = git(&dir, &["rev-parse", "--git-common-dir"]).map(abs);
        let mut watch: Vec<PathBuf> = Vec::new();
        if let Some(g) = &git_dir {
            watch.push(g.join("HEAD"));
            if let Ok(head) = std::fs::read_to_string(g.join("HEAD")) {
                if let (Some(r), Some(c)) = (head.trim().strip_prefix("ref: "), &common) {
                    watch.push(c.join(r));
                }
            }
        }
        if let Some(c) = &common {
            watch.push(c.join("packed-refs"));
        }
        for p in watch.iter().filter(|p| p.exists()) {
            println!("cargo:rerun-if-changed={}", p.display());
        }
    }
    println!(
        "cargo:rustc-env=STIFFBENCH_GIT_COMMIT={}",
        commit.unwrap_or_default()
    );
}
