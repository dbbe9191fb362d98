//! The runner: every run of the expansion (or of one shard) on the current rayon pool, each
//! measured against its combination's reference, and the stability tasks; results in index order.

use super::super::data::{EnergySeries, ResultRow, StabRow};
use super::super::spec::{render_value, Reference, Spec};
use super::config::{apply_tolerances, every_for, run_config};
use super::prepare::Prepared;
use super::progress::TaskProgress;
use super::reference::{reference, RefSolution};
use super::stability::frontier;
use crate::experiment::lookup;
use crate::run::simulate;
use rayon::prelude::*;

/// Everything an execution produced (for one shard or all).
pub struct Executed {
    /// rows of results.csv, by run index
    pub rows: Vec<ResultRow>,
    /// rows of stability.csv, by task index
    pub stability: Vec<StabRow>,
    /// energy series of the runs chosen for the energy plot
    pub energy: Vec<EnergySeries>,
    /// reasons references are missing, by combination
    pub reference_notes: Vec<String>,
}

/// Runs the runs and stability tasks of `shard` (all without a shard) on the current rayon pool.
pub fn execute(spec: &Spec, prep: &Prepared, shard: Option<(usize, usize)>, quiet: bool) -> Executed {
    let in_shard = |i: usize| shard.is_none_or(|(k, n)| i % n == k);
    let run_ids: Vec<usize> = (0..spec.n_runs()).filter(|&i| in_shard(i)).collect();
    let (refs, reference_notes) = references(spec, prep, &run_ids);
    let ref_of = |i: usize| {
        let key = spec.reference_of(i);
        &refs.iter().find(|(k, _)| *k == key).expect("computed").1
    };
    let progress = TaskProgress::new(run_ids.len(), "runs", quiet);
    let combos = spec.combinations();
    let results: Vec<(ResultRow, Option<EnergySeries>)> = run_ids
        .par_iter()
        .map(|&i| {
            let (c, ii, _) = spec.run_at(i);
            let (row, series) = run_one(spec, prep, i, ref_of(i), &combos[c]);
            let status = if row.completed() { "completed" } else { "diverged" };
            progress.tick(
                &format!("{} {} {status}", spec.integrators[ii], level_text(spec, i)),
                quiet,
            );
            (row, series)
        })
        .collect();
    progress.finish();
    let mut rows = Vec::with_capacity(results.len());
    let mut energy = Vec::new();
    for (r, s) in results {
        rows.push(r);
        energy.extend(s);
    }
    match spec.repeats {
        Some(n) => time_serially(spec, prep, &mut rows, n, quiet),
        None => {
            // one sample each, taken in the accuracy pass: alone only on a pool of one thread
            let serial = rayon::current_num_threads() == 1 || rows.len() <= 1;
            for r in &mut rows {
                let w = r.wall_s;
                r.set_timings(&[w], serial);
            }
        }
    }
    let stability = match &spec.stability {
        None => Vec::new(),
        Some(_) => {
            let ids: Vec<usize> = (0..spec.n_stability()).filter(|&k| in_shard(k)).collect();
            stability_tasks(spec, prep, &ids, quiet)
        }
    };
    Executed {
        rows,
        stability,
        energy,
        reference_notes,
    }
}

/// The references the runs `run_ids` need (in parallel; see [`Spec::reference_of`]), and the notes
/// on the missing ones (by combination, or by reference for a reference scene).
fn references(spec: &Spec, prep: &Prepared, run_ids: &[usize]) -> (Vec<(usize, RefSolution)>, Vec<String>) {
    let mut needed: Vec<usize> = run_ids.iter().map(|&i| spec.reference_of(i)).collect();
    needed.sort_unstable();
    needed.dedup();
    let refs: Vec<(usize, RefSolution)> = needed
        .par_iter()
        .map(|&k| (k, reference(spec, prep, k)))
        .collect();
    let mut reference_notes = Vec::new();
    let by_combination = !matches!(spec.reference, Reference::Scene(_));
    for (c, r) in &refs {
        if let RefSolution::Missing(why) = r {
            if !matches!(spec.reference, Reference::None) {
                let combo = if by_combination {
                    spec.combinations()[*c]
                        .iter()
                        .map(render_value)
                        .collect::<Vec<_>>()
                        .join(", ")
                } else {
                    String::new()
                };
                reference_notes.push(if combo.is_empty() {
                    why.clone()
                } else {
                    format!("({combo}) {why}")
                });
            }
        }
    }
    crate::experiment::sort_notes(spec, &mut reference_notes);
    (refs, reference_notes)
}

/// "dt=H" or "rtol=R" of run `i` (progress lines).
fn level_text(spec: &Spec, i: usize) -> String {
    let l = spec.level_of(i);
    match l.tol {
        Some((r, _)) => format!("rtol={r}"),
        None => format!("dt={}", l.dt),
    }
}

/// The timing pass of `repeats = n`: every run again `n` times, one at a time on this thread
/// (the accuracy pass ran them in parallel), as configured for its accuracy run; the rows get
/// the median, fastest and slowest wall times.
fn time_serially(spec: &Spec, prep: &Prepared, rows: &mut [ResultRow], n: usize, quiet: bool) {
    let progress = TaskProgress::new(rows.len() * n, "timed runs (one at a time)", quiet);
    for row in rows.iter_mut() {
        let (c, _, _) = spec.run_at(row.run_index);
        let sc = &prep.scenes[c];
        let cfg = config_of(spec, prep, row.run_index);
        let mut walls = Vec::with_capacity(n);
        for _ in 0..n {
            let o = simulate(&sc.system, sc.state.clone(), &cfg);
            walls.push(o.summary.wall_s);
            progress.tick(
                &format!("{} {}", row.integrator, level_text(spec, row.run_index)),
                quiet,
            );
        }
        row.set_timings(&walls, true);
    }
    progress.finish();
}

/// The configuration of run `i`: its integrator, step and tolerances, and its recording (the
/// energy plot's runs and `max-sampled` record every [`every_for`] steps, the others only the
/// first and last).
fn config_of(spec: &Spec, prep: &Prepared, i: usize) -> crate::run::RunConfig {
    let (c, ii, _) = spec.run_at(i);
    let sc = &prep.scenes[c];
    let level = spec.level_of(i);
    let mut cfg = run_config(spec, sc, &spec.integrators[ii], level.dt, prep.t_end);
    apply_tolerances(&mut cfg.opts, level.tol);
    cfg.trajectory = spec.error_norm.sampled();
    let n = cfg.n_steps();
    cfg.every = if spec.records_energy(i) || cfg.trajectory {
        every_for(spec, n)
    } else {
        n
    };
    cfg
}

/// Run `i` (of the swept combination `combo`), measured against `reference`: its row, and its
/// energy series when it is plotted.
fn run_one(
    spec: &Spec,
    prep: &Prepared,
    i: usize,
    reference: &RefSolution,
    combo: &[toml::Value],
) -> (ResultRow, Option<EnergySeries>) {
    let (c, ii, _) = spec.run_at(i);
    let sc = &prep.scenes[c];
    let name = &spec.integrators[ii];
    let cfg = config_of(spec, prep, i);
    let keep_energy = spec.records_energy(i);
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let (error, more) = if lookup::completed(&o) {
        (
            reference.error(sc, &o, spec.error_norm, prep.t_end),
            reference.more_errors(sc, &o, prep.t_end),
        )
    } else {
        (None, Default::default())
    };
    let mut row = ResultRow::from_outcome(i, &o, error, combo.iter().map(render_value).collect());
    row.more_errors = more;
    if lookup::integrator_info(name).is_some_and(|i| i.adaptive) {
        row.rtol = Some(cfg.opts.rtol);
        row.atol = Some(cfg.opts.atol);
    }
    let series = keep_energy.then(|| EnergySeries::from_record(i, name, &o));
    (row, series)
}

/// The stability tasks `ids` (in parallel), in index order.
fn stability_tasks(spec: &Spec, prep: &Prepared, ids: &[usize], quiet: bool) -> Vec<StabRow> {
    let progress = TaskProgress::new(ids.len(), "stability", quiet);
    let out: Vec<StabRow> = ids
        .par_iter()
        .map(|&k| {
            let r = frontier(spec, prep, k);
            progress.tick(
                &format!("{} ks={}", r.integrator, crate::limits::fmt_num(r.stiffness)),
                quiet,
            );
            r
        })
        .collect();
    progress.finish();
    out
}
