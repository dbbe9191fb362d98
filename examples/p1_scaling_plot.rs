//! Draws the P1 scaling figures of docs/performance.md from the measured table
//! `docs/results/p1-scaling/p1-scaling.csv` (the session-2 run of `cargo bench --bench cloth_step`
//! and of the peer `cloth.py bench`, see docs/performance.md):
//!
//! ```text
//! cargo run --release --example p1_scaling_plot [-- CSV OUT_DIR]
//! ```
//! writes `step-time.svg` (median step against unknowns, log-log, with an `n^1.5` guide) and
//! `speed-up.svg` (the peer's step over ours, with the issue's targets), each with a PNG beside
//! it, into the CSV's folder.

use std::path::{Path, PathBuf};
use stiffbench::experiment::plot::{draw, png_while, Kind, Plot, Scale, Series};

fn main() -> Result<(), String> {
    let _png = png_while(true);
    let mut args = std::env::args().skip(1);
    let csv_path = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "docs/results/p1-scaling/p1-scaling.csv".into()),
    );
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| csv_path.parent().unwrap_or(Path::new(".")).to_path_buf());
    let mut rd = csv::Reader::from_path(&csv_path).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let head = rd.headers().map_err(|e| e.to_string())?.clone();
    let col = |name: &str| {
        head.iter()
            .position(|h| h == name)
            .ok_or(format!("no column {name}"))
    };
    let (cu, cp, cs, cq) = (col("unknowns")?, col("peer_ms")?, col("seq_ms")?, col("par_ms")?);
    let mut rows = Vec::new();
    for r in rd.records() {
        let r = r.map_err(|e| e.to_string())?;
        let f = |c: usize| r[c].parse::<f64>().map_err(|e| format!("{}: {e}", &r[c]));
        rows.push((f(cu)?, f(cp)?, f(cs)?, f(cq)?));
    }
    let series = |label: &str, color: usize, pick: fn(&(f64, f64, f64, f64)) -> f64| Series {
        label: label.into(),
        points: rows.iter().map(|r| (r.0, pick(r))).collect(),
        kind: Kind::LinePoints,
        color,
    };
    // n^1.5 through the first sequential point
    let (n0, s0) = (rows[0].0, rows[0].2);
    let guide = Series {
        label: "n^1.5 (guide)".into(),
        points: rows.iter().map(|r| (r.0, s0 * (r.0 / n0).powf(1.5))).collect(),
        kind: Kind::Dashed,
        color: 7,
    };
    draw(
        &out.join("step-time.svg"),
        &Plot {
            title: "P1 cloth: one implicit-euler-linearized step, 2 cores".into(),
            xlabel: "unknowns (3 N^2 - 6)".into(),
            ylabel: "median step (ms)".into(),
            x: Scale::Log,
            y: Scale::Log,
            series: vec![
                series("numpy + CHOLMOD (2 threads)", 0, |r| r.1),
                series("stiffbench, one thread", 1, |r| r.2),
                series("stiffbench --parallel (two domains)", 2, |r| r.3),
                guide,
            ],
        },
    )?;
    let targets = Series {
        label: "targets (3x at N = 64, 2x at N = 128)".into(),
        points: vec![(rows[1].0, 3.0), (rows[2].0, 2.0)],
        kind: Kind::Points,
        color: 3,
    };
    draw(
        &out.join("speed-up.svg"),
        &Plot {
            title: "P1 cloth: peer step / stiffbench step".into(),
            xlabel: "unknowns (3 N^2 - 6)".into(),
            ylabel: "speed-up over numpy + CHOLMOD".into(),
            x: Scale::Log,
            y: Scale::Fixed(0.0, 4.5),
            series: vec![
                series("one thread", 1, |r| r.1 / r.2),
                series("--parallel", 2, |r| r.1 / r.3),
                targets,
            ],
        },
    )?;
    println!(
        "wrote {} and {}",
        out.join("step-time.svg").display(),
        out.join("speed-up.svg").display()
    );
    Ok(())
}
