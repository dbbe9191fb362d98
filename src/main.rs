//! The `stiffbench` command line: a thin layer over the library.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use stiffbench::constraint::Method;
use stiffbench::contact::ContactMethod;
use stiffbench::integrate::IntegratorKind;
use stiffbench::linalg::SolverKind;
use stiffbench::model::{Formulation, Stiffness};
use stiffbench::output::folder::{self, FolderError};
use stiffbench::output::visual::VisualOptions;
use stiffbench::provenance::Provenance;
use stiffbench::request::{RunRequest, TrajectoryFormat};
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene;

#[derive(Parser)]
#[command(
    name = "stiffbench",
    version,
    about = "Numerical experiments on stiff mechanical systems"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// (run, check, experiment) memory limit in bytes for generated scenes and a run's records,
    /// e.g. 4000000000, 512M, 16G (default: the machine's memory)
    #[arg(long, global = true, value_name = "BYTES", value_parser = stiffbench::limits::parse_bytes)]
    max_memory: Option<u64>,
    /// (run, experiment) the most steps one run may take (default 1e9)
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    max_steps: Option<u64>,
}

/// A parser of the names of a library enum's values (`all`, listed in that order; `name` names
/// one), so that the command line accepts exactly what the library defines.
fn named<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(all.iter().map(move |&t| name(t))).try_map(move |s: String| {
        all.iter()
            .copied()
            .find(|&t| name(t) == s)
            .ok_or_else(|| format!("unknown value '{s}'"))
    })
}

#[derive(clap::Args, Clone)]
struct SolveArgs {
    /// force Jacobian for implicit integrators
    #[arg(long, value_parser = named(&Stiffness::ALL, Stiffness::name), default_value = "projected")]
    stiffness: Stiffness,
    /// linear solver for implicit integrators
    #[arg(long, value_parser = named(&SolverKind::ALL, SolverKind::name), default_value = "direct")]
    solver: SolverKind,
    /// split the sparse Cholesky over two threads (two domains and a separator) when the system
    /// has at least 1500 free coordinates and a small separator; sequential otherwise
    #[arg(long)]
    parallel: bool,
    /// relative tolerance of rk45
    #[arg(long, allow_hyphen_values = true)]
    rtol: Option<f64>,
    /// absolute tolerance of rk45
    #[arg(long, allow_hyphen_values = true)]
    atol: Option<f64>,
    /// Newton tolerance of the implicit integrators (scaled residual, m/s): sets both the absolute
    /// and the relative tolerance to T, stopping at max|R_i/m_i| <= T (1 + max|v|)
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    newton_tol: Option<f64>,
    /// Newton's absolute tolerance (m/s; default 1e-10): stop at max|R_i/m_i| <= atol + rtol max|v|
    #[arg(long, value_name = "ATOL", allow_hyphen_values = true)]
    newton_atol: Option<f64>,
    /// Newton's relative tolerance (default 1e-10; see --newton-atol)
    #[arg(long, value_name = "RTOL", allow_hyphen_values = true)]
    newton_rtol: Option<f64>,
    /// Newton iteration limit
    #[arg(long, allow_negative_numbers = true)]
    newton_max_iter: Option<usize>,
}

#[derive(clap::Args, Clone, Default)]
struct VisualArgs {
    /// write every recorded state as a frame file into OUT/frames/: obj or vtk
    #[arg(long, value_name = "obj|vtk")]
    frames: Option<String>,
    /// write a PNG of the final state (of the scene's springs and triangles)
    #[arg(long, value_name = "FILE.png")]
    image: Option<PathBuf>,
    /// write an animated GIF of the run
    #[arg(long, value_name = "FILE.gif")]
    gif: Option<PathBuf>,
    /// projection of the PNG and GIF: xy, xz, yz or iso (default xy in 2D, xz in 3D)
    #[arg(long, value_name = "xy|xz|yz|iso")]
    view: Option<String>,
}

impl VisualArgs {
    /// Whether a frame file or picture is asked for (they need the recorded states).
    fn wants_states(&self) -> bool {
        self.frames.is_some() || self.image.is_some() || self.gif.is_some()
    }
}

/// `stiffbench run`
#[derive(clap::Args)]
struct RunArgs {
    /// scene file (TOML)
    scene: PathBuf,
    /// integrator (overrides the scene's [integrator] name)
    #[arg(long)]
    integrator: Option<String>,
    /// time step in s
    #[arg(long, allow_hyphen_values = true)]
    dt: Option<f64>,
    /// end time in s
    #[arg(long, allow_hyphen_values = true)]
    t_end: Option<f64>,
    /// override a scene value by dotted path: spring.0.ks=1e6, spring.*.ks=1e6, gravity=[0,0,-1]
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// write every K-th step (the first and last always)
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    every: usize,
    /// output folder (default results/<scene>-<integrator>-dt<dt>)
    #[arg(long)]
    out: Option<PathBuf>,
    /// how to write the recorded states: trajectory.csv (csv), x.npy, v.npy and t.npy (npy,
    /// float64 (T, N, 3) and (T,) arrays for numpy.load), or nothing (none)
    #[arg(long, value_parser = named(&TrajectoryFormat::ALL, TrajectoryFormat::name), default_value = "csv")]
    trajectory: TrajectoryFormat,
    /// write into an --out that holds other files (they are kept; only stiffbench's own files
    /// there are replaced), and replace an existing --image/--gif file
    #[arg(long)]
    force: bool,
    /// how hard constraints are kept (overrides the scene's [constraints] method)
    #[arg(long, value_parser = named(&Method::ALL, Method::name))]
    constraints: Option<Method>,
    /// how contacts are resolved (overrides the scene's [contact] method)
    #[arg(long, value_parser = named(&ContactMethod::ALL, ContactMethod::name))]
    contact: Option<ContactMethod>,
    /// how the implicit Newton steps treat the soft terms (overrides [integrator] formulation)
    #[arg(long, value_parser = named(&Formulation::ALL, Formulation::name))]
    formulation: Option<Formulation>,
    #[command(flatten)]
    solve: SolveArgs,
    #[command(flatten)]
    visual: VisualArgs,
}

#[derive(Subcommand)]
#[allow(clippy::large_enum_variant)]
enum Command {
    /// Run one scene with one integrator and step
    Run(RunArgs),
    /// Run an experiment: integrators x steps x swept values, with a report
    Experiment {
        /// experiment file (TOML)
        file: PathBuf,
        /// output folder (default results/<experiment name>)
        #[arg(long)]
        out: Option<PathBuf>,
        /// parallel runs (default: all cores)
        #[arg(long, allow_negative_numbers = true)]
        jobs: Option<usize>,
        /// run only shard I of N (0-based: runs whose index % N == I)
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// write into an --out that holds other files (they are kept; only stiffbench's own
        /// files there are replaced)
        #[arg(long)]
        force: bool,
        /// the cost of the work-precision diagram and the speed verdicts: `wall` (median wall
        /// time) or `nfe` (force evaluations); replaces the file's `[plot] cost`
        #[arg(long, value_name = "wall|nfe")]
        cost: Option<String>,
    },
    /// Join the results of shards into one results.csv and report
    Merge {
        /// shard output folders
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// output folder
        #[arg(long)]
        out: PathBuf,
        /// write into an --out that holds other files (they are kept; only stiffbench's own
        /// files there are replaced)
        #[arg(long)]
        force: bool,
    },
    /// Validate a scene and print what it contains
    Check {
        /// scene file (TOML)
        scene: PathBuf,
        /// override a scene value by dotted path
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// List integrators, models and linear solvers
    List,
    /// Benchmarks: `lj` is LAMMPS's bench/in.lj (peer: benches/peers/lammps_lj.sh); `lj-rebuild`
    /// the neighbour list's and the implicit pattern's rebuilds (how often, what they cost);
    /// `lj-scaling` the serial and the parallel force at `--sizes`; prints CSV (docs/pairs.md)
    Bench {
        /// which benchmark: lj, lj-rebuild, lj-scaling
        #[arg(value_parser = ["lj", "lj-rebuild", "lj-scaling"])]
        what: String,
        /// fcc cells on each axis (20: 32 000 atoms)
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=400))]
        cells: u64,
        /// steps
        #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
        steps: u64,
        /// velocity seeds, one run each
        #[arg(long, value_delimiter = ',', default_value = "87287")]
        seeds: Vec<u64>,
        /// rayon-parallel force (per-thread buffers)
        #[arg(long)]
        parallel: bool,
        /// lj-rebuild: the integrator of the counted run
        #[arg(long, default_value = "velocity-verlet")]
        integrator: String,
        /// lj-rebuild: the step
        #[arg(long, default_value_t = 0.005)]
        dt: f64,
        /// lj-rebuild: repetitions of each timed build (the median is printed)
        #[arg(long, default_value_t = 21, value_parser = clap::value_parser!(u64).range(1..=10_000))]
        repeats: u64,
        /// lj-scaling: fcc cells on each axis, one row each (10, 20, 40: 4000, 32 000, 256 000 atoms)
        #[arg(long, value_delimiter = ',', default_value = "10,20,40")]
        sizes: Vec<u64>,
    },
}

/// `stiffbench bench lj`: one CSV row per seed.
fn bench_lj(cells: usize, steps: usize, seeds: &[u64], parallel: bool) -> Result<(), Failure> {
    use stiffbench::bench_lj::{run_lj, LjBench, HEADER};
    println!("{HEADER}");
    for &seed in seeds {
        let b = LjBench {
            cells,
            steps,
            seed,
            parallel,
        };
        let r = run_lj(&b).map_err(|m| Failure::Input(BadInput(format!("bench lj: {m}"))))?;
        println!("{}", r.row(seed, steps));
    }
    Ok(())
}

/// `stiffbench bench lj-rebuild`: one CSV row.
fn bench_rebuild(cells: u64, steps: u64, integrator: String, dt: f64, repeats: u64) -> Result<(), Failure> {
    use stiffbench::bench_pairs::{rebuild_bench, RebuildBench, REBUILD_HEADER};
    let bad = |m: String| Failure::Input(BadInput(format!("bench lj-rebuild: {m}")));
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(bad(format!("--dt must be positive, got {dt}")));
    }
    let b = RebuildBench {
        cells: cells as usize,
        steps: steps as usize,
        integrator,
        h: dt,
        repeats: repeats as usize,
    };
    let row = rebuild_bench(&b).map_err(bad)?;
    println!("{REBUILD_HEADER}\n{row}");
    Ok(())
}

/// `stiffbench bench lj-scaling`: one CSV row a size.
fn bench_scaling(sizes: &[u64], steps: u64) -> Result<(), Failure> {
    use stiffbench::bench_pairs::{scaling_bench, SCALING_HEADER};
    if let Some(c) = sizes.iter().find(|c| !(1..=400).contains(*c)) {
        return Err(Failure::Input(BadInput(format!(
            "bench lj-scaling: --sizes {c} is not in 1..=400"
        ))));
    }
    println!("{SCALING_HEADER}");
    for &c in sizes {
        let row = scaling_bench(c as usize, steps as usize)
            .map_err(|m| Failure::Input(BadInput(format!("bench lj-scaling: {m}"))))?;
        println!("{row}");
    }
    Ok(())
}

/// Bad input: exit 2 with a message naming the file and key.
struct BadInput(String);

fn main() -> ExitCode {
    // a closed stdout (`stiffbench list | head -1`) ends the process quietly, as for other Unix
    // tools, instead of a panic in `println!` (Rust ignores SIGPIPE by default)
    #[cfg(unix)]
    // SAFETY: resetting one signal's disposition to its default before any thread is started
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // SIGINT/SIGTERM: remove the unfinished output folders, exit 130/143
    if let Err(e) = stiffbench::output::folder::install_signal_cleanup() {
        eprintln!("stiffbench: warning: cannot catch SIGINT/SIGTERM: {e}");
    }
    let cli = Cli::parse();
    stiffbench::limits::set_max_memory(cli.max_memory);
    stiffbench::limits::set_max_steps(cli.max_steps);
    let result = match cli.command {
        None => showcase(),
        Some(Command::List) => {
            list();
            Ok(())
        }
        Some(Command::Check { scene, set }) => check(&scene, &set),
        Some(Command::Experiment {
            file,
            out,
            jobs,
            shard,
            force,
            cost,
        }) => experiment(
            &file,
            out.as_deref(),
            jobs,
            shard.as_deref(),
            force,
            cost.as_deref(),
        ),
        Some(Command::Merge { dirs, out, force }) => {
            stiffbench::experiment::merge_with(&dirs, &out, force).map_err(Failure::from)
        }
        Some(Command::Run(args)) => run(&args),
        Some(Command::Bench {
            what,
            cells,
            steps,
            seeds,
            parallel,
            integrator,
            dt,
            repeats,
            sizes,
        }) => match what.as_str() {
            "lj-rebuild" => bench_rebuild(cells, steps, integrator, dt, repeats),
            "lj-scaling" => bench_scaling(&sizes, steps),
            _ => bench_lj(cells as usize, steps as usize, &seeds, parallel),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(BadInput(msg))) => {
            eprintln!("stiffbench: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Internal(msg)) => {
            eprintln!("stiffbench: internal error: {msg}");
            ExitCode::from(1)
        }
    }
}

enum Failure {
    Input(BadInput),
    Internal(String),
}

impl From<scene::InputError> for Failure {
    fn from(e: scene::InputError) -> Self {
        Failure::Input(BadInput(e.to_string()))
    }
}

impl From<FolderError> for Failure {
    fn from(e: FolderError) -> Self {
        match e {
            FolderError::Input(m) => Failure::Input(BadInput(m)),
            FolderError::Io(m) => Failure::Internal(m),
        }
    }
}

impl From<stiffbench::experiment::ExperimentError> for Failure {
    fn from(e: stiffbench::experiment::ExperimentError) -> Self {
        match e {
            stiffbench::experiment::ExperimentError::Input(m) => Failure::Input(BadInput(m)),
            stiffbench::experiment::ExperimentError::Internal(m) => Failure::Internal(m),
        }
    }
}

fn experiment(
    file: &Path,
    out: Option<&Path>,
    jobs: Option<usize>,
    shard: Option<&str>,
    force: bool,
    cost: Option<&str>,
) -> Result<(), Failure> {
    let cost = match cost {
        None => None,
        Some(c) => match stiffbench::experiment::spec::Cost::from_name(c) {
            Some(c) => Some(c),
            None => return Err(bad(file, "--cost", &format!("expected wall or nfe, found '{c}'"))),
        },
    };
    let shard = match shard {
        None => None,
        Some(text) => {
            let parsed = text
                .split_once('/')
                .and_then(|(i, n)| Some((i.trim().parse::<usize>().ok()?, n.trim().parse::<usize>().ok()?)));
            match parsed {
                Some((i, n)) if n > 0 && i < n => Some((i, n)),
                _ => {
                    return Err(bad(
                        file,
                        "--shard",
                        &format!("'{text}' is not I/N with 0 <= I < N"),
                    ))
                }
            }
        }
    };
    stiffbench::experiment::check_jobs(jobs)
        .map_err(|e| Failure::Input(BadInput(format!("{}: {e}", file.display()))))?;
    // run_file says where it wrote the report
    stiffbench::experiment::run_file_cost(file, out, jobs, shard, force, cost)?;
    Ok(())
}

fn bad(file: &Path, key: &str, msg: &str) -> Failure {
    Failure::Input(BadInput(format!("{}: {key}: {msg}", file.display())))
}

fn list() {
    println!("integrators:");
    println!(
        "  {:<27} {:>5}  {:<9} {:<10} {:<11} summary",
        "name", "order", "kind", "symplectic", "stability"
    );
    for i in IntegratorKind::ALL.map(IntegratorKind::info) {
        println!(
            "  {:<27} {:>5}  {:<9} {:<10} {:<11} {}",
            i.name,
            i.order,
            if i.implicit { "implicit" } else { "explicit" },
            if i.symplectic { "yes" } else { "no" },
            i.stability,
            i.summary
        );
    }
    println!("models (force terms, as `check` names them; where a scene names them):");
    for m in stiffbench::model::MODELS {
        println!("  {:<27} {}: {}", m.term, m.table, m.what);
    }
    println!("generators and element tables (docs/scene.md, docs/generators.md):");
    for t in stiffbench::scene::deform::TABLES {
        let what = match t {
            "chain" => "[[chain]]: a hanging chain (hair) of n particles with structural and bend springs",
            "cloth" => "[[cloth]]: an nx x ny cloth grid, springs and/or the Baraff-Witkin energies",
            "lattice" => "[[lattice]]: a 3D lattice (jelly cube), springs, braces and tetrahedral volume",
            "mesh" => "[[mesh]]: a triangle mesh from an OBJ file, edge and bend springs",
            "area" => "[[area]]: one triangle area element on three particles",
            "volume" => "[[volume]]: one tetrahedron volume element on four particles",
            _ => "(see docs/scene.md)",
        };
        println!("  {t:<27} {what}");
    }
    println!("constraints ([[constraint]] kind):");
    for (k, what) in [
        (
            "distance",
            "rigid rod: C = |x_a - x_b| - L (or to an anchor); with min/max a distance limit C >= 0",
        ),
        (
            "circle",
            "bead on a circle: C = (|x - c|^2 - R^2)/2 (and n.(x - c) in 3D)",
        ),
        ("sphere", "bead on a sphere: C = (|x - c|^2 - R^2)/2"),
        (
            "line",
            "slide along a line: C = the components of x - p normal to it",
        ),
        ("plane", "slide on a plane: C = n.(x - p)"),
        ("pin", "held at a point: C = x - p"),
    ] {
        println!("  {k:<27} {what}");
    }
    println!("constraint methods (--constraints):");
    for m in Method::ALL {
        println!("  {:<27} {}", m.name(), constraint_method_text(m));
    }
    println!("obstacles and contact (--contact): [[plane]], [[sphere]] (inside or outside), distance limits");
    for m in ContactMethod::ALL {
        println!("  {:<27} {}", m.name(), contact_method_text(m));
    }
    println!("linear solvers (--solver):");
    for k in SolverKind::ALL {
        println!("  {:<27} {}", k.name(), solver_text(k));
    }
    println!(
        "  {:<27} direct, split by a separator into two domains factored on two threads (from {} unknowns)",
        "direct --parallel",
        stiffbench::linalg::split::MIN_UNKNOWNS
    );
    println!("stiffness (--stiffness):");
    for m in Stiffness::ALL {
        println!("  {:<27} {}", m.name(), stiffness_text(m));
    }
}

/// `list`'s line on a constraint method.
fn constraint_method_text(m: Method) -> &'static str {
    match m {
        Method::Auto => {
            "projection for symplectic-euler/velocity-verlet, kkt for implicit integrators, multipliers otherwise (default)"
        }
        Method::Multipliers => "Lagrange multipliers, J W J^T lambda = -Jdot v - J W f - ks C - kd Cdot",
        Method::Projection => "SHAKE/RATTLE position and velocity projection",
        Method::Penalty => "stiff soft energy penalty_ks/2 |C|^2",
        Method::Kkt => "velocity-level KKT rows inside the implicit Newton steps (quasi-definite LDL^T)",
    }
}

/// `list`'s line on a contact method.
fn contact_method_text(m: ContactMethod) -> &'static str {
    match m {
        ContactMethod::Qp => {
            "QP over velocities with clarabel, restitution, Coulomb friction cones (default)"
        }
        ContactMethod::Simple => "reflect the normal velocity with restitution; push back or interpolate",
    }
}

/// `list`'s line on a linear solver.
fn solver_text(k: SolverKind) -> &'static str {
    match k {
        SolverKind::Direct => "sparse Cholesky (faer), symbolic factorization reused; LDL^T then LU fallback",
        SolverKind::Cg => "Jacobi-preconditioned conjugate gradient",
    }
}

/// `list`'s line on a stiffness mode.
fn stiffness_text(m: Stiffness) -> &'static str {
    match m {
        Stiffness::Projected => "each element's stiffness projected to PSD (default)",
        Stiffness::Exact => "exact element stiffness (may be indefinite)",
        // internal to Newton's recovery iteration; not in Stiffness::ALL, so never listed
        Stiffness::GaussNewton => "projected, springs' transverse term left out (internal)",
    }
}

/// bodies.csv, and trajectory.csv rewritten with the particles alone (scenes with rigid bodies).
fn write_body_files(
    dir: &Path,
    outcome: &stiffbench::run::Outcome,
    sc: &scene::Scene,
) -> std::io::Result<()> {
    use stiffbench::output::bodies;
    let layout = &sc.system.layout;
    bodies::write_bodies(&dir.join("bodies.csv"), outcome, layout, &sc.bodies)?;
    bodies::write_particles(&dir.join("trajectory.csv"), outcome, layout, sc.counts.particles)
}

/// `stiffbench check`'s lines on the rigid bodies.
fn print_bodies(sc: &scene::Scene) {
    if sc.bodies.is_empty() {
        return;
    }
    let layout = &sc.system.layout;
    let fixed = sc.bodies.iter().filter(|b| layout.is_fixed(b.index)).count();
    println!("  bodies: {} ({fixed} fixed)", sc.bodies.len());
    for (i, b) in sc.bodies.iter().enumerate() {
        let p = &b.props;
        let shape = format!("{:?}", b.shape);
        let shape = shape.split([' ', '{']).next().unwrap_or("").to_lowercase();
        let moments = if sc.dim == 3 {
            format!(
                "[{:.6e}, {:.6e}, {:.6e}]",
                p.moments[0], p.moments[1], p.moments[2]
            )
        } else {
            format!("{:.6e}", p.moments[2])
        };
        println!(
            "  body {i}: {shape}, mass {:.6e} kg, principal moments {moments} kg m^2",
            p.mass
        );
    }
}

fn check(path: &Path, set: &[String]) -> Result<(), Failure> {
    let sc = scene::load(path, set)?;
    let c = &sc.counts;
    println!("scene {}: dim {}", path.display(), sc.dim);
    // not moved by forces: at rest (fixed) or at a prescribed non-zero velocity (moving handles)
    let layout = &sc.system.layout;
    let handles = (0..c.particles)
        .filter(|&p| layout.is_fixed(p))
        .filter(|&p| sc.state.v[layout.dofs(p)].iter().any(|&u| u != 0.0))
        .count();
    println!(
        "  particles: {} ({} fixed, {} moving handles, {} free)",
        c.particles,
        c.fixed - handles,
        handles,
        c.particles - c.fixed
    );
    print_bodies(&sc);
    println!("  degrees of freedom: {} moving ({} in all)", c.dofs, layout.nv());
    for (name, count) in &c.terms {
        println!("  term {name}: {count}");
    }
    let cs = &sc.system.constraints;
    if !cs.is_empty() {
        println!(
            "  constraints: {} ({} rows), method {}",
            cs.n_elements(),
            cs.n_rows(),
            cs.settings.method.name()
        );
    }
    let ct = &sc.system.contacts;
    if !ct.is_empty() {
        println!(
            "  obstacles: {}, distance limits: {}, contact method {}",
            ct.obstacles.len(),
            ct.limits.len(),
            ct.settings.method.name()
        );
    }
    let i = &sc.integrator;
    println!(
        "  integrator: {} dt {} t_end {}",
        i.name.as_deref().unwrap_or("(none)"),
        i.dt.map_or("(none)".into(), |v| v.to_string()),
        i.t_end.map_or("(none)".into(), |v| v.to_string())
    );
    Ok(())
}

/// The request the flags make (checked by [`RunRequest::config`], which the Python package
/// shares).
fn request(a: &RunArgs) -> RunRequest {
    let s = &a.solve;
    RunRequest {
        integrator: a.integrator.clone(),
        dt: a.dt,
        t_end: a.t_end,
        every: a.every,
        constraints: a.constraints,
        contact: a.contact,
        formulation: a.formulation,
        stiffness: s.stiffness,
        solver: s.solver,
        parallel: s.parallel,
        rtol: s.rtol,
        atol: s.atol,
        newton_tol: s.newton_tol,
        newton_atol: s.newton_atol,
        newton_rtol: s.newton_rtol,
        newton_max_iter: s.newton_max_iter,
    }
}

/// The run's configuration from the flags and the scene's `[integrator]` table, validated.
fn run_config(a: &RunArgs, sc: &scene::Scene) -> Result<RunConfig, Failure> {
    let mut cfg = request(a).config(&a.scene.display().to_string(), sc)?;
    cfg.progress = true;
    Ok(cfg)
}

/// The default run folder: `results/<scene>-<integrator>-dt<dt>`, so that runs at different
/// steps do not share a folder.
fn default_run_dir(scene: &Path, cfg: &RunConfig) -> PathBuf {
    let stem = scene
        .file_stem()
        .map_or("scene".into(), |s| s.to_string_lossy().to_string());
    PathBuf::from("results").join(format!("{stem}-{}-dt{}", cfg.integrator, cfg.dt))
}

fn run(a: &RunArgs) -> Result<(), Failure> {
    let path = a.scene.as_path();
    let tables = request(a).tables();
    let sc = scene::load_with(path, &a.set, &tables)?;
    let cfg = run_config(a, &sc)?;
    let dir = a.out.clone().unwrap_or_else(|| default_run_dir(path, &cfg));
    let mut expected = vec!["summary.json", "energy.csv", "particles.csv"];
    expected.extend(a.trajectory.files());
    let mut staged = folder::stage(&dir, "run", &[path], &expected, a.force).map_err(|e| in_file(path, e))?;
    let (inside, outside) = visual_options(&a.visual, &mut staged, path)?;
    let mut cfg = cfg;
    // the states are recorded for the trajectory file and for the frames and pictures
    cfg.trajectory = a.trajectory != TrajectoryFormat::None || a.visual.wants_states();
    let mut outcome = simulate(&sc.system, sc.state.clone(), &cfg);
    let options = cfg.options_record(&sc.system);
    outcome.summary.provenance = Some(Provenance::new(path, &a.set, options));
    stiffbench::output::write_run_files_as(staged.dir(), &outcome, &sc.system.layout, a.trajectory)
        .map_err(|e| Failure::Internal(format!("writing {}: {e}", dir.display())))?;
    if !sc.bodies.is_empty() {
        write_body_files(staged.dir(), &outcome, &sc)
            .map_err(|e| Failure::Internal(format!("writing {}: {e}", dir.display())))?;
    }
    let visuals = |vis| {
        stiffbench::output::visual::write_visuals_with_bodies(&outcome, &sc.system, sc.dim, vis, &sc.bodies)
            .map_err(|e| Failure::Internal(format!("writing the frames and pictures: {e}")))
    };
    let frames = visuals(&inside)?;
    let tmp_frames = staged.dir().join("frames");
    staged.commit().map_err(|e| in_file(path, e))?;
    visuals(&outside)?;
    let s = &outcome.summary;
    println!(
        "{}: {} steps of {} s with {} in {:.3} s; energy {:.6e} -> {:.6e} J{}",
        s.status,
        s.steps,
        s.dt,
        s.integrator,
        s.wall_s,
        s.energy.initial,
        s.energy.final_,
        s.reason.as_ref().map_or(String::new(), |r| format!(" ({r})"))
    );
    println!("wrote {}", dir.display());
    if inside.frames.is_some() {
        let n = frames.iter().filter(|p| p.starts_with(&tmp_frames)).count();
        println!("wrote {n} frames into {}", dir.join("frames").display());
    }
    for p in [&a.visual.image, &a.visual.gif].into_iter().flatten() {
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// A folder error of a run on `path`: bad input names the scene file too.
fn in_file(path: &Path, e: FolderError) -> Failure {
    match e {
        FolderError::Input(m) => Failure::Input(BadInput(format!("{}: {m}", path.display()))),
        other => Failure::from(other),
    }
}

/// Checks the visual flags (bad input names the flag) before the run starts. Returns what to
/// write into the staged folder (frames, pictures inside `--out`) and what to write after it is
/// in place (pictures elsewhere, checked not to replace a file stiffbench did not write).
fn visual_options(
    v: &VisualArgs,
    staged: &mut folder::Staged,
    path: &Path,
) -> Result<(VisualOptions, VisualOptions), Failure> {
    use stiffbench::output::image::View;
    use stiffbench::output::visual::FrameFormat;
    let mut inside = VisualOptions::default();
    if let Some(f) = &v.frames {
        let format = FrameFormat::parse(f)
            .ok_or_else(|| bad(path, "--frames", &format!("'{f}' is not obj or vtk")))?;
        inside.frames = Some((staged.dir().join("frames"), format));
    }
    if let Some(name) = &v.view {
        inside.view = Some(
            View::parse(name)
                .ok_or_else(|| bad(path, "--view", &format!("'{name}' is not one of xy, xz, yz, iso")))?,
        );
    }
    let mut outside = VisualOptions {
        view: inside.view,
        ..VisualOptions::default()
    };
    for (p, want, key) in [(&v.image, "png", "--image"), (&v.gif, "gif", "--gif")] {
        let Some(p) = p else { continue };
        match p.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case(want) => {}
            _ => {
                return Err(bad(
                    path,
                    key,
                    &format!("'{}' must name a .{want} file", p.display()),
                ))
            }
        }
        let target = staged.place(p, key).map_err(|e| in_file(path, e))?;
        let set = if target.starts_with(staged.dir()) {
            &mut inside
        } else {
            &mut outside
        };
        if key == "--image" {
            set.image = Some(target);
        } else {
            set.gif = Some(target);
        }
    }
    Ok((inside, outside))
}

/// `cargo run --release` with no arguments: the built-in showcase.
fn showcase() -> Result<(), Failure> {
    stiffbench::showcase::run(Path::new("results/showcase")).map_err(Failure::from)
}
