#![doc(hidden)]
//! The default showcase (`cargo run --release` with no arguments): a small experiment built into
//! the binary (`experiments/showcase.toml`, included at compile time) on the built-in stiff chain.
//! It compares six integrators over five steps and three stiffnesses (work-precision, error
//! against step, energy against time) and finds their stability frontier, in a few seconds, and
//! writes `report.md` with its plots into the given folder.

use crate::experiment::{self, ExperimentError, RunOptions};
use std::path::Path;

/// The showcase experiment file.
pub const EXPERIMENT: &str = include_str!("../experiments/showcase.toml");

/// Runs the showcase into `dir` (for example `results/showcase`) and prints where to look.
///
/// A `dir` that holds files stiffbench did not write (or that an older stiffbench wrote without
/// a manifest) is bad input: the showcase has no `--force`, so the message says to move it away.
pub fn run(dir: &Path) -> Result<(), ExperimentError> {
    let t = std::time::Instant::now();
    eprintln!("stiffbench showcase: 6 integrators x 5 steps x 3 stiffnesses on the built-in stiff chain, plus the stability frontier");
    let opts = RunOptions {
        out: Some(dir.to_path_buf()),
        jobs: None,
        shard: None,
        quiet: false,
    };
    let out = experiment::run_text(EXPERIMENT, Path::new("showcase.toml"), &opts).map_err(|e| match e {
        ExperimentError::Input(m) => ExperimentError::Input(format!(
            "{m}\n(the showcase always writes into '{}': move that folder away to run it again)",
            dir.display()
        )),
        e => e,
    })?;
    let report = out.join("report.md");
    let text = std::fs::read_to_string(&report)
        .map_err(|e| ExperimentError::Internal(format!("{}: {e}", report.display())))?;
    // print the findings section
    let mut on = false;
    for line in text.lines() {
        if line.starts_with("## Findings") {
            on = true;
            println!("Findings:");
            continue;
        }
        if on && line.starts_with("## ") {
            break;
        }
        if on && !line.is_empty() {
            println!("{line}");
        }
    }
    println!();
    println!("Report:  {}", report.display());
    println!("Plots:   {}", out.join("*.svg").display());
    println!(
        "Data:    {} (one row per run), {}",
        out.join("results.csv").display(),
        out.join("stability.csv").display()
    );
    println!(
        "Done in {:.1} s. Run your own: stiffbench experiment experiments/work-precision.toml",
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
