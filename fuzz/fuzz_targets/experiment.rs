//! Experiment files: text -> `experiment::spec::Spec::parse` (no run, no file read or written),
//! then the combinations and overrides the runner would derive from it.
//! What must hold: nothing panics, aborts, hangs or allocates without bound.
#![no_main]

mod limit_alloc;

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use stiffbench::experiment::spec::Spec;

/// Specs with more runs than this are parsed but their combinations are not listed.
const MAX_LISTED_RUNS: usize = 10_000;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(spec) = Spec::parse(text, Path::new("experiments/fuzz.toml")) else {
        return;
    };
    let n = spec.n_runs();
    if n > MAX_LISTED_RUNS {
        return;
    }
    for combo in spec.combinations() {
        let _ = spec.overrides(&combo);
    }
    for i in 0..n.min(16) {
        let _ = spec.run_at(i);
        let _ = spec.records_energy(i);
    }
    let _ = spec.n_stability();
    let _ = spec.energy_combination();
    let _ = spec.energy_dt();
});
