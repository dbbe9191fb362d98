//! Output folders that never lose a user's file.
//!
//! Every command that writes a folder (`run`, `experiment`, `merge`) goes through [`Staged`]:
//!
//! ```text
//! stage(out, command, inputs, force)      checks --out before any work:
//!   out is a file                         -> refused (bad input)
//!   out equals or contains an input file  -> refused
//!   out missing or empty                  -> fresh
//!   out holds .stiffbench-manifest.json of the same command -> an earlier output: its listed
//!                                            files are stiffbench's own, the rest are kept
//!   anything else                         -> refused unless --force; with --force the files a
//!                                            manifest lists are still the only ones replaced
//! -> a temporary folder .stiffbench-XXXX beside out, filled by the command, then
//! commit()                                moves the new files into out (a file there that is not
//!                                          stiffbench's own refuses the commit, nothing moved),
//!                                          removes the old own files not written again (stale
//!                                          frames), and writes the manifest last.
//! ```
//! The manifest (`.stiffbench-manifest.json` in `out`) records the command and the files written
//! (relative paths), and the files written outside `out` (`--image`, `--gif`).
//!
//! [`install_signal_cleanup`] removes the temporary folders of the running commands on SIGINT and
//! SIGTERM and exits with 130 or 143; a commit in progress finishes first.

use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fs;
use std::io;
use std::path::{Component, Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// The name of the manifest file in every output folder.
pub const MANIFEST: &str = ".stiffbench-manifest.json";

/// Prefix of the temporary folders written beside `--out`.
pub const TEMP_PREFIX: &str = ".stiffbench-";

/// What an output folder holds of stiffbench's own.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// the stiffbench version that wrote it
    pub stiffbench: String,
    /// the command: "run", "experiment" or "merge"
    pub command: String,
    /// the files written, relative to the folder, sorted
    pub files: Vec<String>,
    /// files written outside the folder by the same command (`--image`, `--gif`), absolute
    #[serde(default)]
    pub outside: Vec<String>,
}

/// Why an output folder cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub enum FolderError {
    /// bad input (exit status 2): the message names `--out` (or the flag at fault)
    Input(String),
    /// the file system failed (exit status 1)
    Io(String),
}

impl std::fmt::Display for FolderError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FolderError::Input(m) | FolderError::Io(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for FolderError {}

fn io_err(path: &Path, e: io::Error) -> FolderError {
    FolderError::Io(format!("{}: {e}", path.display()))
}

/// The temporary folders of the commands running in this process (removed on a signal).
static ACTIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn active() -> MutexGuard<'static, Vec<PathBuf>> {
    ACTIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Catches SIGINT and SIGTERM: removes the temporary folders of the commands in progress (after
/// a commit in progress), then exits with 128 + the signal (130, 143). Call once, from `main`.
pub fn install_signal_cleanup() -> io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])?;
    std::thread::Builder::new()
        .name("stiffbench-signals".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                // holding the lock: no commit starts or runs while we clean up and exit
                let dirs = active();
                for d in dirs.iter() {
                    let _ = fs::remove_dir_all(d);
                }
                eprintln!("stiffbench: interrupted; the unfinished output was removed");
                std::process::exit(128 + sig);
            }
        })?;
    Ok(())
}

/// A path made absolute and lexically normal (`.` and `..` resolved), its existing part resolved
/// through symlinks.
pub fn absolute(path: &Path) -> PathBuf {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(path)
    };
    let mut norm = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                norm.pop();
            }
            Component::CurDir => {}
            other => norm.push(other),
        }
    }
    // resolve the longest existing prefix through symlinks
    let mut rest = Vec::new();
    let mut head = norm.clone();
    loop {
        if let Ok(c) = head.canonicalize() {
            return rest
                .iter()
                .rev()
                .fold(c, |p: PathBuf, s: &std::ffi::OsString| p.join(s));
        }
        match (head.file_name().map(|s| s.to_os_string()), head.parent()) {
            (Some(name), Some(parent)) => {
                rest.push(name);
                head = parent.to_path_buf();
            }
            _ => return norm,
        }
    }
}

/// The files under `dir` (not following symlinks; a symlink counts as a file), relative, sorted;
/// the manifest left out.
fn list_files(dir: &Path) -> io::Result<BTreeSet<String>> {
    let mut out = BTreeSet::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        for entry in fs::read_dir(dir.join(&rel))? {
            let entry = entry?;
            let r = rel.join(entry.file_name());
            if entry.file_type()?.is_dir() {
                stack.push(r);
            } else if r != Path::new(MANIFEST) {
                out.insert(rel_string(&r));
            }
        }
    }
    Ok(out)
}

fn rel_string(p: &Path) -> String {
    p.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

/// A manifest entry is honoured only as a plain relative path inside the folder.
fn safe_relative(entry: &str) -> bool {
    let p = Path::new(entry);
    !entry.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)))
}

fn read_manifest(dir: &Path) -> Option<Manifest> {
    let text = fs::read_to_string(dir.join(MANIFEST)).ok()?;
    let mut m: Manifest = serde_json::from_str(&text).ok()?;
    m.files.retain(|f| safe_relative(f));
    Some(m)
}

/// An output folder being written: a temporary folder beside `out`, moved into place by
/// [`Staged::commit`], removed if dropped uncommitted.
#[derive(Debug)]
pub struct Staged {
    out: PathBuf,
    tmp: PathBuf,
    command: String,
    /// stiffbench's own files in `out` now (from its manifest)
    own: BTreeSet<String>,
    /// files outside `out` that this command will write
    outside: Vec<String>,
    /// stiffbench's own files outside `out` (from the manifest)
    own_outside: BTreeSet<String>,
    force: bool,
    done: bool,
}

/// A short list of paths for a message.
fn some_of(files: &[&String]) -> String {
    let mut s: Vec<String> = files.iter().take(3).map(|f| format!("'{f}'")).collect();
    if files.len() > 3 {
        s.push(format!("and {} more", files.len() - 3));
    }
    s.join(", ")
}

/// stiffbench's own files in the existing folder `out` (and outside it), from its manifest;
/// refuses a folder that is not an earlier output of `command` (unless `force`), or that holds a
/// file of someone else's at one of the `expected` names.
fn existing_own(
    out: &Path,
    command: &str,
    expected: &[&str],
    force: bool,
) -> Result<(BTreeSet<String>, BTreeSet<String>), FolderError> {
    let shown = out.display();
    let bad = |m: String| FolderError::Input(format!("--out: '{shown}' {m}"));
    let mut own = BTreeSet::new();
    let mut own_outside = BTreeSet::new();
    if !out.is_dir() {
        return Ok((own, own_outside));
    }
    let files = list_files(out).map_err(|e| io_err(out, e))?;
    let manifest = read_manifest(out);
    if let Some(m) = &manifest {
        if m.command != command && !force {
            return Err(bad(format!(
                "holds the output of `stiffbench {}`, not of `stiffbench {command}`; give \
                 --force to replace stiffbench's files there, or choose another folder",
                m.command
            )));
        }
        own = m.files.iter().cloned().collect();
        own_outside = m.outside.iter().cloned().collect();
    }
    let foreign: Vec<&String> = files.iter().filter(|f| !own.contains(*f)).collect();
    if manifest.is_none() && !foreign.is_empty() && !force {
        return Err(bad(format!(
            "is not empty and is not an earlier stiffbench output (it holds {}); give \
             --force to write beside these files (they are kept), or choose another folder",
            some_of(&foreign)
        )));
    }
    for name in expected {
        let hit = foreign.iter().find(|f| f.as_str() == *name);
        if let Some(f) = hit {
            return Err(bad(format!(
                "holds '{f}', which stiffbench did not write and would replace; move it \
                 away or choose another folder"
            )));
        }
    }
    Ok((own, own_outside))
}

/// Checks `out` for `command` and opens a temporary folder beside it. `inputs` are the files
/// (or folders) the command reads: `out` must not be or contain any of them. `expected` are
/// names (relative paths) the command surely writes: a file there that is not stiffbench's own
/// refuses the folder now rather than after the work.
pub fn stage(
    out: &Path,
    command: &str,
    inputs: &[&Path],
    expected: &[&str],
    force: bool,
) -> Result<Staged, FolderError> {
    let shown = out.display();
    let bad = |m: String| FolderError::Input(format!("--out: '{shown}' {m}"));
    let meta = fs::symlink_metadata(out).ok();
    if meta.as_ref().is_some_and(|m| !m.is_dir()) && !out.is_dir() {
        return Err(bad(
            "is a file, not a folder; stiffbench does not replace it".into()
        ));
    }
    let abs_out = absolute(out);
    for input in inputs {
        if abs_out == absolute(input) || absolute(input).starts_with(&abs_out) {
            return Err(bad(format!(
                "holds the input '{}'; stiffbench will not write its output over its input \
                 (choose another folder)",
                input.display()
            )));
        }
    }
    let (own, own_outside) = existing_own(out, command, expected, force)?;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
    let mut reg = active();
    let tmp = tempfile::Builder::new()
        .prefix(TEMP_PREFIX)
        .tempdir_in(&parent)
        .map_err(|e| io_err(&parent, e))?
        .keep();
    reg.push(tmp.clone());
    Ok(Staged {
        out: out.to_path_buf(),
        tmp,
        command: command.to_string(),
        own,
        outside: Vec::new(),
        own_outside,
        force,
        done: false,
    })
}

impl Staged {
    /// The temporary folder to write into.
    pub fn dir(&self) -> &Path {
        &self.tmp
    }

    /// The destination folder.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Where to write a file the user named (`--image FILE`, key `key`): inside `out`, its place
    /// in the temporary folder (it becomes one of the folder's files); outside, the path itself,
    /// checked now: an existing file there that this command did not write before (per the
    /// manifest) is refused unless `--force`.
    pub fn place(&mut self, path: &Path, key: &str) -> Result<PathBuf, FolderError> {
        let abs = absolute(path);
        let abs_out = absolute(&self.out);
        if let Ok(rel) = abs.strip_prefix(&abs_out) {
            if rel.as_os_str().is_empty() {
                return Err(FolderError::Input(format!(
                    "{key}: '{}' is the output folder",
                    path.display()
                )));
            }
            return Ok(self.tmp.join(rel));
        }
        let name = abs.to_string_lossy().into_owned();
        if fs::symlink_metadata(path).is_ok() {
            if path.is_dir() {
                return Err(FolderError::Input(format!(
                    "{key}: '{}' is a folder",
                    path.display()
                )));
            }
            if !self.own_outside.contains(&name) && !self.force {
                return Err(FolderError::Input(format!(
                    "{key}: '{}' exists and was not written by this command into '{}'; give \
                     --force to replace it, or name another file",
                    path.display(),
                    self.out.display()
                )));
            }
        }
        self.outside.push(name);
        Ok(path.to_path_buf())
    }

    /// Moves the written files into `out`, removes stiffbench's old files that were not written
    /// again, and writes the manifest. A file in `out` that is not stiffbench's own and has the
    /// name of a new one refuses the commit (bad input) before anything is moved.
    pub fn commit(mut self) -> Result<(), FolderError> {
        let mut reg = active();
        let result = self.commit_locked();
        reg.retain(|p| p != &self.tmp);
        let _ = fs::remove_dir_all(&self.tmp);
        self.done = true;
        result
    }

    fn commit_locked(&self) -> Result<(), FolderError> {
        let new = list_files(&self.tmp).map_err(|e| io_err(&self.tmp, e))?;
        let mut outside = self.outside.clone();
        outside.sort();
        outside.dedup();
        let manifest = Manifest {
            stiffbench: env!("CARGO_PKG_VERSION").to_string(),
            command: self.command.clone(),
            files: new.iter().cloned().collect(),
            outside,
        };
        let text = serde_json::to_string_pretty(&manifest).map_err(|e| FolderError::Io(e.to_string()))?;
        let tmp_manifest = self.tmp.join(MANIFEST);
        fs::write(&tmp_manifest, text + "\n").map_err(|e| io_err(&tmp_manifest, e))?;
        if fs::symlink_metadata(&self.out).is_err() {
            return fs::rename(&self.tmp, &self.out).map_err(|e| io_err(&self.out, e));
        }
        for rel in &new {
            let dest = self.out.join(rel);
            let taken = fs::symlink_metadata(&dest).is_ok() || self.blocked_by_file(rel);
            if taken && !self.own.contains(rel) {
                return Err(FolderError::Input(format!(
                    "--out: '{}' holds '{rel}', which stiffbench did not write and would \
                     replace; nothing was written (move it away or choose another folder)",
                    self.out.display()
                )));
            }
        }
        for rel in self.own.difference(&new) {
            let p = self.out.join(rel);
            let _ = fs::remove_file(&p);
            let mut dir = p.parent();
            while let Some(d) = dir.filter(|d| *d != self.out) {
                if fs::remove_dir(d).is_err() {
                    break;
                }
                dir = d.parent();
            }
        }
        for rel in &new {
            let dest = self.out.join(rel);
            if let Some(p) = dest.parent() {
                fs::create_dir_all(p).map_err(|e| io_err(p, e))?;
            }
            fs::rename(self.tmp.join(rel), &dest).map_err(|e| io_err(&dest, e))?;
        }
        let dest = self.out.join(MANIFEST);
        fs::rename(&tmp_manifest, &dest).map_err(|e| io_err(&dest, e))
    }

    /// A parent of `rel` inside `out` exists as a file (it could not become a folder).
    fn blocked_by_file(&self, rel: &str) -> bool {
        let mut p = self.out.join(rel);
        while p.pop() && p != self.out {
            if fs::symlink_metadata(&p).is_ok_and(|m| !m.is_dir()) {
                return true;
            }
        }
        false
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let mut reg = active();
            reg.retain(|p| p != &self.tmp);
            let _ = fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manifest_entries_outside_the_folder_are_ignored() {
        assert!(safe_relative("frames/frame_00001.vtk"));
        assert!(!safe_relative("../keep.csv"));
        assert!(!safe_relative("/etc/passwd"));
        assert!(!safe_relative("a/../../b"));
        assert!(!safe_relative(""));
    }

    #[test]
    fn absolute_resolves_dots_of_missing_paths() {
        let d = tempfile::tempdir().unwrap();
        let base = d.path().canonicalize().unwrap();
        assert_eq!(absolute(&d.path().join("x/../y/./z")), base.join("y/z"));
    }

    #[test]
    fn a_refused_commit_moves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("out");
        fs::create_dir_all(&out).unwrap();
        fs::write(out.join("a.csv"), "user").unwrap();
        let s = stage(&out, "run", &[], &[], true).unwrap();
        fs::write(s.dir().join("b.csv"), "new").unwrap();
        fs::write(s.dir().join("a.csv"), "new").unwrap();
        let tmp = s.dir().to_path_buf();
        assert!(matches!(s.commit(), Err(FolderError::Input(_))));
        assert_eq!(fs::read_to_string(out.join("a.csv")).unwrap(), "user");
        assert!(!out.join("b.csv").exists());
        assert!(!tmp.exists());
    }
}
