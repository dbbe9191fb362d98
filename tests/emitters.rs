//! Emitters, lifetimes, kill boxes and the energy accounting of births and deaths (issue 14).

mod common;

use stiffbench::integrate::Options;
use stiffbench::lifecycle::Lifecycle;
use stiffbench::particles::NO_ID;
use stiffbench::run::{simulate, RunConfig};
use stiffbench::scene::{load_str, Scene};

fn scene(text: &str) -> Scene {
    load_str(text, "test.toml", &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn emitter_scene(rate: f64, extra: &str) -> String {
    format!(
        "dim = 3\n[[emitter]]\nrate = {rate}\nposition = [0.0, 0.0, 0.0]\nspread = 0.1\n\
         velocity = [0.0, 0.0, 1.0]\nvelocity_spread = 0.3\nmass = 0.01\ncapacity = 100000\nseed = 5\n{extra}"
    )
}

/// Exact rationals for the dyadic cases: `floor(a / b)` of integers.
fn floor_div(a: i128, b: i128) -> i128 {
    a.div_euclid(b)
}

#[test]
fn birth_counts_equal_the_floor_formula_exactly() {
    // dyadic rates and steps: every quantity is exact in f64, so the per-step formula
    // n = floor((t - t_last) rate), t_last += n / rate is checked in exact integer arithmetic
    for (rate_num, rate_den, dt_num, dt_den, start_k) in [
        (100i128, 1i128, 1i128, 64i128, 0i128),
        (37, 2, 3, 128, 5),
        (1000, 1, 1, 1024, 1),
        (3, 4, 1, 8, 0),
        (64, 1, 1, 64, 2),
        (1, 1, 5, 16, 3),
    ] {
        let rate = rate_num as f64 / rate_den as f64;
        let start = start_k as f64 * dt_num as f64 / dt_den as f64;
        let sc = scene(&emitter_scene(rate, "").replace("seed = 5", &format!("seed = 5\nstart = {start}")));
        let mut s = sc.state.clone();
        let mut lc = Lifecycle::new(&sc.system, &mut s).unwrap();
        // t_last as the exact rational start + k / rate, in units of 1 / (dt_den rate_num)
        let mut t_last_num = start_k * dt_num * rate_num; // (start) * dt_den * rate_num
        for i in 0..600i128 {
            s.t = ((i + 1) * dt_num) as f64 / dt_den as f64;
            lc.after_step(&sc.system, &mut s);
            let row = lc.take_row();
            // t in the same units: t dt_den rate_num
            let t_num = (i + 1) * dt_num * rate_num;
            // (t - t_last) rate = (t_num - t_last_num) / (dt_den rate_num) * rate_num / rate_den
            let want = if t_num < t_last_num {
                0
            } else {
                floor_div(t_num - t_last_num, dt_den * rate_den)
            };
            assert_eq!(
                (row.births + row.refused) as i128,
                want,
                "rate {rate}, dt {dt_num}/{dt_den}, step {i}"
            );
            // t_last += n / rate: n rate_den / rate_num, in units of 1/(dt_den rate_num)
            t_last_num += want * rate_den * dt_den;
        }
    }
}

#[test]
fn birth_counts_follow_the_formula_over_random_rates_and_steps() {
    // rates and steps that are not exact in binary: the cumulative count at every step is
    // floor((min(t, stop) - start) rate) evaluated on the run's own times t = (i + 1) dt
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..40 {
        let rate = 10f64.powf(rng.random_range(0.0..3.5));
        let dt = 10f64.powf(rng.random_range(-3.5..-1.0));
        let start = rng.random_range(0.0..0.05);
        let stop = start + rng.random_range(0.05..0.5);
        let text = emitter_scene(rate, &format!("start = {start}\nstop = {stop}\n"));
        let sc = scene(&text);
        let mut s = sc.state.clone();
        let mut lc = Lifecycle::new(&sc.system, &mut s).unwrap();
        let mut total = 0u64;
        for i in 0..400 {
            s.t = (i + 1) as f64 * dt;
            lc.after_step(&sc.system, &mut s);
            let row = lc.take_row();
            total += row.births + row.refused;
            let t = s.t.min(stop);
            let want = ((t - start) * rate).floor().max(0.0) as u64;
            assert_eq!(total, want, "rate {rate}, dt {dt}, step {i}");
        }
    }
}

#[test]
fn births_beyond_capacity_are_counted_not_made() {
    let text = emitter_scene(1000.0, "").replace("capacity = 100000", "capacity = 50");
    let sc = scene(&text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("symplectic-euler", 0.01, 0.2),
    );
    let p = o.summary.particles.expect("particle counts");
    assert_eq!(p.births + p.refused, 200);
    assert_eq!(p.births, 50);
    assert_eq!(p.alive, 50);
}

fn trajectory_of(text: &str, integrator: &str, dt: f64, t_end: f64) -> stiffbench::run::Outcome {
    let sc = scene(text);
    let mut cfg = RunConfig::new(integrator, dt, t_end);
    cfg.trajectory = true;
    simulate(&sc.system, sc.state.clone(), &cfg)
}

#[test]
fn the_same_seed_gives_the_same_particles_another_seed_others() {
    let extra = "lifetime = 0.3\nlifetime_spread = 0.1\n";
    let base = emitter_scene(300.0, extra).replace("capacity = 100000", "capacity = 200");
    let a = trajectory_of(&base, "velocity-verlet", 0.01, 0.5);
    let b = trajectory_of(&base, "velocity-verlet", 0.01, 0.5);
    let c = trajectory_of(
        &base.replace("seed = 5", "seed = 6"),
        "velocity-verlet",
        0.01,
        0.5,
    );
    assert_eq!(a.record.x, b.record.x);
    assert_eq!(a.record.v, b.record.v);
    assert_eq!(a.record.ids, b.record.ids);
    assert_eq!(a.summary.particles, b.summary.particles);
    assert_ne!(a.record.x, c.record.x);
}

/// For each id: the times of the records at which it is alive, and its slot.
fn lives(o: &stiffbench::run::Outcome) -> std::collections::BTreeMap<u64, (Vec<f64>, usize)> {
    let rec = &o.record;
    let n = rec.ids.len() / rec.times.len();
    let mut out = std::collections::BTreeMap::new();
    for (r, &t) in rec.times.iter().enumerate() {
        for (p, &id) in rec.ids[r * n..(r + 1) * n].iter().enumerate() {
            if id != NO_ID {
                out.entry(id).or_insert((Vec::new(), p)).0.push(t);
            }
        }
    }
    out
}

#[test]
fn each_particle_dies_in_the_step_that_holds_its_death_time() {
    let extra = "lifetime = 0.25\nlifetime_spread = 0.1\n";
    let text = emitter_scene(97.0, extra).replace("capacity = 100000", "capacity = 60");
    let sc = scene(&text);
    let dt = 0.01;
    let o = trajectory_of(&text, "symplectic-euler", dt, 1.0);
    // the lifetimes drawn, in birth order: the emitter's own draws again
    let pop = sc.system.population.as_ref().unwrap();
    let spec = &pop.emitters[0].0;
    let mut rng = spec.rng();
    let lives = lives(&o);
    assert!(lives.len() > 80, "{} particles", lives.len());
    let t_end = *o.record.times.last().unwrap();
    let mut seen_ids = std::collections::BTreeSet::new();
    for (id, (times, _)) in &lives {
        let life = spec.draw(3, &mut rng).lifetime;
        let born = times[0];
        let last = *times.last().unwrap();
        assert!(seen_ids.insert(*id));
        // dies at the end of the first step ending at or after born + life
        let death = born + life;
        if death <= t_end - dt {
            assert!(
                last < death + 1e-9 && last + dt >= death - 1e-9,
                "id {id}: born {born}, life {life}, last alive {last}"
            );
        } else {
            assert!(last >= t_end - 1e-9 || last + dt >= death - 1e-9);
        }
    }
    // ids are consecutive from 0 (no scene particles) and never reused
    assert_eq!(*lives.keys().next().unwrap(), 0);
    assert_eq!(*lives.keys().last().unwrap() as usize, lives.len() - 1);
}

#[test]
fn particles_leaving_the_kill_box_die_at_the_end_of_that_step() {
    // no forces: x = x0 + v t along +x at 1 m/s from a point; kill box x <= 0.3
    let text = "dim = 2\n[[emitter]]\nrate = 50.0\nposition = [0.0, 0.0]\nvelocity = [1.0, 0.0]\n\
                mass = 1.0\ncapacity = 40\nkill_box = { min = [-1.0, -1.0], max = [0.3, 1.0] }\n";
    let o = trajectory_of(text, "explicit-euler", 0.02, 1.0);
    let lives = lives(&o);
    assert!(lives.len() > 30);
    for (id, (times, _)) in &lives {
        let born = times[0];
        let last = *times.last().unwrap();
        // alive while x = t - born <= 0.3; dead at the first step end with x > 0.3
        assert!(last - born <= 0.3 + 1e-9, "id {id} alive at x = {}", last - born);
        if last < 0.98 {
            assert!(
                last - born + 0.02 > 0.3 - 1e-9,
                "id {id} died early at x = {}",
                last - born
            );
        }
    }
    let p = o.summary.particles.unwrap();
    assert!(p.deaths > 20);
    assert_eq!(p.births, p.deaths + p.alive);
}

#[test]
fn free_fall_with_births_keeps_the_accounted_energy() {
    // velocity Verlet integrates a constant force exactly: E - E0 - born + removed stays at
    // round-off, while E itself changes by the energy of hundreds of births and deaths
    let extra = "lifetime = 0.4\nlifetime_spread = 0.2\n";
    let text = emitter_scene(400.0, extra)
        .replace("capacity = 100000", "capacity = 300")
        .replacen(
            "dim = 3\n",
            "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[[particle]]\nx = [0.0, 0.0, 5.0]\nmass = 2.0\n",
            1,
        );
    let sc = scene(&text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("velocity-verlet", 0.005, 1.0),
    );
    let p = o.summary.particles.unwrap();
    assert!(p.births > 300 && p.deaths > 100, "{p:?}");
    let moved = p.energy_born.abs() + p.energy_removed.abs();
    assert!(moved > 1.0, "births carry energy: {moved}");
    let drift = o.summary.energy.max_abs_drift;
    assert!(drift < 1e-9 * (1.0 + moved), "accounted drift {drift}");
    assert!((o.summary.energy.final_ - o.summary.energy.initial).abs() > 0.1);

    // symplectic Euler errs by O(h) per particle: the accounted drift is its own, not round-off
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("symplectic-euler", 0.005, 1.0),
    );
    let drift = o.summary.energy.max_abs_drift;
    // one particle of 2 kg falling 1 s: |dE| = m g^2 h t / 2 at most ~ 0.5 J; bounded, not zero
    assert!(
        drift > 1e-6 && drift < 1.0,
        "symplectic Euler accounted drift {drift}"
    );
}

/// A fresh scene holding the particles alive in `s` as plain particles, with `forces`.
fn fresh_scene(forces: &str, sc: &Scene, s: &stiffbench::state::State, ids: &[u64]) -> (Scene, Vec<usize>) {
    let mut text = format!("dim = 3\n{forces}\n");
    let mut slots = Vec::new();
    for (p, &id) in ids.iter().enumerate() {
        if id == NO_ID {
            continue;
        }
        let (x, v) = (&s.x[3 * p..3 * p + 3], &s.v[3 * p..3 * p + 3]);
        let m = sc.system.mass.m[3 * p];
        text += &format!("[[particle]]\nx = {x:?}\nv = {v:?}\nmass = {m}\n");
        slots.push(p);
    }
    (scene(&text), slots)
}

#[test]
fn implicit_steps_with_births_agree_with_a_fresh_system() {
    let forces = "gravity = [0.0, 0.0, -9.81]\n[[drag]]\nkd = 0.002\n\
                  [[field]]\nkind = \"vortex\"\ncentre = [0.0, 0.0, 0.0]\nstrength = 0.5\ncore = 0.2\nkd = 0.01\n";
    let text = format!(
        "{forces}{}",
        emitter_scene(200.0, "lifetime = 0.2\n").replace("capacity = 100000", "capacity = 64")
    )
    .replacen("dim = 3\n", "", 1);
    let text = format!("dim = 3\n{text}");
    let sc = scene(&text);
    let h = 0.01;
    for name in ["implicit-euler", "implicit-midpoint", "bdf2"] {
        let mut s = sc.state.clone();
        let mut lc = Lifecycle::new(&sc.system, &mut s).unwrap();
        let mut integ = common::make(name, &sc.system, &Options::default());
        for _ in 0..40 {
            integ.step(&sc.system, &mut s, h).unwrap();
            if lc.after_step(&sc.system, &mut s) {
                integ.restart();
            }
        }
        // one more step of the system with slots, one of a fresh system of the alive particles
        let (fresh, slots) = fresh_scene(forces, &sc, &s, lc.ids());
        assert!(slots.len() > 10 && slots.len() < 64, "{} alive", slots.len());
        let mut s_fresh = fresh.state.clone();
        s_fresh.t = s.t;
        let mut integ_fresh = common::make(name, &fresh.system, &Options::default());
        integ.restart(); // the fresh one starts without history too
        let parked: Vec<f64> = s.x.clone();
        integ.step(&sc.system, &mut s, h).unwrap();
        integ_fresh.step(&fresh.system, &mut s_fresh, h).unwrap();
        let mut worst = 0.0f64;
        for (q, &p) in slots.iter().enumerate() {
            for k in 0..3 {
                worst = worst.max((s.x[3 * p + k] - s_fresh.x[3 * q + k]).abs());
                worst = worst.max((s.v[3 * p + k] - s_fresh.v[3 * q + k]).abs() * h);
            }
        }
        assert!(worst < 1e-12, "{name}: differs by {worst}");
        // the parked slots did not move
        for (p, &id) in lc.ids().iter().enumerate() {
            if id == NO_ID {
                assert_eq!(
                    &s.x[3 * p..3 * p + 3],
                    &parked[3 * p..3 * p + 3],
                    "{name}: slot {p} moved"
                );
                assert_eq!(&s.v[3 * p..3 * p + 3], &[0.0; 3], "{name}: slot {p} moves");
            }
        }
    }
}

#[test]
fn parked_slots_take_no_part_in_contacts_or_energies() {
    // a plane through the emitter's centre: parked slots sit on it and must make no rows; the
    // attractor's potential must not count them
    let text = "dim = 3\ngravity = [0.0, 0.0, -9.81]\n\
                [[field]]\nkind = \"attractor\"\ncentre = [0.0, 0.0, 2.0]\nstrength = 1.0\neps = 0.1\n\
                [[plane]]\nnormal = [0.0, 0.0, 1.0]\noffset = 0.0\nrestitution = 0.5\n\
                [[emitter]]\nrate = 10.0\nstart = 10.0\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\ncapacity = 20\n";
    let sc = scene(text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("implicit-euler", 0.01, 0.1),
    );
    assert_eq!(o.summary.energy.initial, 0.0);
    assert_eq!(o.summary.energy.max_abs_drift, 0.0);
    assert_eq!(o.summary.stats.contact_solves, 0, "{:?}", o.summary.stats);
}

#[test]
fn bad_emitter_tables_name_the_key() {
    let base = emitter_scene(10.0, "");
    for (from, to, key) in [
        ("rate = 10", "rate = -1", "emitter[0].rate"),
        ("capacity = 100000", "capacity = 0", "emitter[0].capacity"),
        (
            "capacity = 100000",
            "capacity = 1000000000000",
            "emitter[0].capacity",
        ),
        (
            "spread = 0.1",
            "spread = 0.1\nregion = \"cone\"",
            "emitter[0].region",
        ),
        ("spread = 0.1", "region = \"box\"", "emitter[0].size"),
        (
            "spread = 0.1",
            "spread = 0.1\nregion = \"box\"",
            "emitter[0].spread",
        ),
        ("mass = 0.01", "mass = 0.01\ncolour = 1", "emitter[0].colour"),
        (
            "mass = 0.01",
            "mass = 0.01\nlifetime = 1.0\nlifetime_spread = 2.0",
            "emitter[0].lifetime_spread",
        ),
        (
            "mass = 0.01",
            "mass = 0.01\nkill_box = { min = [0.0, 0.0, 0.0], max = [1.0, -1.0, 1.0] }",
            "emitter[0].kill_box.max",
        ),
        (
            "position = [0.0, 0.0, 0.0]",
            "position = [0.0, 0.0]",
            "emitter[0].position",
        ),
        (
            "mass = 0.01",
            "mass = 0.01\nstop = 0.0\nstart = 1.0",
            "emitter[0].stop",
        ),
    ] {
        let text = base.replacen(from, to, 1);
        let e = load_str(&text, "test.toml", &[]).expect_err(to);
        assert_eq!(e.key, key, "{to}: {e}");
    }
}

#[test]
fn symplectic_euler_loses_half_m_g2_h2_per_particle_step_exactly() {
    // symplectic Euler under a constant g: v' = v - g h, z' = z + h v', so
    // E' - E = 1/2 m (v' - v)(v' + v) + m g h v' = -1/2 m g^2 h^2 for every particle that moves
    // through the step, whatever its state. The accounted drift E - E(0) - born + removed after
    // the run is therefore -1/2 g^2 h^2 sum over steps of the mass alive in it: a closed form the
    // lifecycle's accounting must meet (a birth or death counted wrong shifts it by ~0.1 J).
    let (g, h, m_own, m) = (9.81, 0.005, 2.0, 0.01);
    let extra = "lifetime = 0.4\nlifetime_spread = 0.2\n";
    let text = emitter_scene(400.0, extra)
        .replace("capacity = 100000", "capacity = 300")
        .replacen(
            "dim = 3\n",
            &format!(
                "dim = 3\ngravity = [0.0, 0.0, -{g}]\n[[particle]]\nx = [0.0, 0.0, 5.0]\nmass = {m_own}\n"
            ),
            1,
        );
    let sc = scene(&text);
    let o = simulate(
        &sc.system,
        sc.state.clone(),
        &RunConfig::new("symplectic-euler", h, 1.0),
    );
    let rows = &o.record.particles;
    assert_eq!(rows.len(), 201, "one row a step");
    // the mass alive through step k is the alive count after the lifecycle of step k - 1
    let mass_steps: f64 = rows[..rows.len() - 1]
        .iter()
        .map(|(_, c, _)| m_own + m * (c.alive - 1) as f64)
        .sum();
    let want = -0.5 * g * g * h * h * mass_steps;
    let e0 = o.summary.energy.initial;
    let got = rows.last().unwrap().2 - e0;
    let p = o.summary.particles.unwrap();
    assert!(p.births > 300 && p.deaths > 100, "{p:?}");
    assert!(want < -0.04, "{want}");
    assert!(
        (got - want).abs() < 1e-9 * (1.0 + e0.abs()),
        "accounted drift {got}, closed form {want}"
    );
}

#[test]
fn inactive_slots_receive_and_exert_nothing() {
    // gravity, drag and a vortex field (with Jacobians): an inactive slot placed anywhere, moving,
    // gets zero force and zero Jacobian rows and columns, and changes no other particle's force
    use stiffbench::linalg::JacobianSink;
    use stiffbench::model::Stiffness;
    struct Blocks(Vec<(Vec<usize>, Vec<f64>, Vec<f64>)>);
    impl JacobianSink for Blocks {
        fn add_block(&mut self, dofs: &[usize], dfdx: Option<&[f64]>, dfdv: Option<&[f64]>) {
            let k = dofs.len() * dofs.len();
            self.0.push((
                dofs.to_vec(),
                dfdx.map_or(vec![0.0; k], |a| a.to_vec()),
                dfdv.map_or(vec![0.0; k], |a| a.to_vec()),
            ));
        }
    }
    let text = "dim = 3\ngravity = [0.0, 0.0, -9.81]\n[[drag]]\nkd = 0.3\n\
                [[field]]\nkind = \"vortex\"\ncentre = [0.0, 0.0, 0.0]\nstrength = 2.0\ncore = 0.2\nkd = 0.5\n\
                [[particle]]\nx = [0.3, 0.1, 0.2]\nv = [0.1, 0.0, 0.0]\nmass = 1.0\n\
                [[emitter]]\nrate = 100.0\nposition = [0.0, 0.0, 0.0]\nspread = 0.3\n\
                velocity = [0.2, 0.1, 0.0]\nvelocity_spread = 0.05\nmass = 0.5\ncapacity = 4\nseed = 2\n";
    let sc = scene(text);
    let mut s = sc.state.clone();
    let mut lc = Lifecycle::new(&sc.system, &mut s).unwrap();
    s.t = 0.02; // two births: slots 1 and 2 alive, 3 and 4 parked
    lc.after_step(&sc.system, &mut s);
    assert_eq!(lc.ids()[1..], [1, 2, NO_ID, NO_ID]);
    let force = |s: &stiffbench::state::State| {
        let mut f = vec![0.0; s.v.len()];
        sc.system.force(s.t, &s.x, &s.v, &mut f);
        f
    };
    let jac = |s: &stiffbench::state::State| {
        let mut b = Blocks(Vec::new());
        sc.system.add_jacobians(s.t, &s.x, &s.v, Stiffness::Exact, &mut b);
        b.0
    };
    let (f0, j0) = (force(&s), jac(&s));
    let mut energies = stiffbench::system::Energies::default();
    sc.system.energies(&s.x, &s.v, &mut energies);
    let pot0 = energies.potential();
    // move the parked slots somewhere strong in every field, with velocities
    let mut moved = s.clone();
    for (k, c) in (9..15).zip([0.05, -0.02, 0.3, 0.7, 1.1, -0.4]) {
        moved.x[k] = c;
        moved.v[k] = 2.0 * c;
    }
    let f1 = force(&moved);
    assert_eq!(f0, f1, "a parked slot changed a force");
    assert!(
        f1[9..].iter().all(|&c| c == 0.0),
        "a parked slot feels {:?}",
        &f1[9..]
    );
    assert!(
        f1[..9].iter().all(|&c| c != 0.0),
        "active particles feel the terms"
    );
    sc.system.energies(&moved.x, &moved.v, &mut energies);
    assert_eq!(energies.potential(), pot0);
    let j1 = jac(&moved);
    assert_eq!(j0, j1);
    let mut nonzero_active = 0;
    for (dofs, dx, dv) in &j1 {
        let k = dofs.len();
        for r in 0..k {
            for c in 0..k {
                let touches = dofs[r] >= 9 || dofs[c] >= 9;
                let (a, b) = (dx[r * k + c], dv[r * k + c]);
                if touches {
                    assert!(
                        a == 0.0 && b == 0.0,
                        "block {dofs:?} has {a}, {b} on a parked slot"
                    );
                } else if a != 0.0 || b != 0.0 {
                    nonzero_active += 1;
                }
            }
        }
    }
    assert!(
        nonzero_active > 6,
        "the active particles have Jacobians: {nonzero_active}"
    );
}

#[test]
fn huge_capacities_are_refused_before_anything_is_allocated() {
    // under a memory limit of 10 GB (2000 B a slot): one emitter of 3e6 slots loads' estimate
    // passes, two do not, and the second names the key
    stiffbench::limits::set_max_memory(Some(10_000_000_000));
    let one = "[[emitter]]\nrate = 1.0\nposition = [0.0, 0.0, 0.0]\nmass = 1.0\ncapacity = 3000000\n";
    let e = load_str(&format!("dim = 3\n{one}{one}"), "big.toml", &[]).expect_err("refused");
    stiffbench::limits::set_max_memory(None);
    assert_eq!(e.key, "emitter[1].capacity", "{e}");
    assert!(e.to_string().contains("6.0e6"), "{e}");
    for cap in ["100000001", "9223372036854775807", "-5"] {
        let text = format!("dim = 3\n{}", one.replace("3000000", cap));
        let e = load_str(&text, "big.toml", &[]).expect_err(cap);
        assert_eq!(e.key, "emitter[0].capacity", "{cap}: {e}");
    }
}

#[test]
fn bad_emitter_keys_exit_2_naming_file_and_key_and_write_nothing() {
    let dir = std::env::temp_dir().join(format!("stiffbench-emitters-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (from, to, key) in [
        ("rate = 10", "rate = 0", "emitter[0].rate"),
        (
            "mass = 0.01",
            "mass = 0.01\nvelocity_spred = 1.0",
            "velocity_spred",
        ),
        (
            "capacity = 100000",
            "capacity = 100000000000",
            "emitter[0].capacity",
        ),
    ] {
        let path = dir.join("bad.toml");
        std::fs::write(&path, emitter_scene(10.0, "").replacen(from, to, 1)).unwrap();
        let out_dir = dir.join("out");
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_stiffbench"))
            .arg("run")
            .arg(&path)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{to}: {err}");
        assert!(err.contains("bad.toml") && err.contains(key), "{to}: {err}");
        assert!(!out_dir.exists(), "{to}: bad input must write nothing");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn aged_pictures_colour_and_fade_by_age_and_hide_empty_slots() {
    use stiffbench::output::age::{colour, opacity, OLD, YOUNG};
    use stiffbench::output::image::{render_aged, Fit, RenderOptions, View};
    use stiffbench::output::obj::Topology;
    let mut opts = RenderOptions::new(120, 60, View::XY);
    opts.point_radius = 6.0;
    let fit = Fit {
        lo: [0.0, -1.0],
        hi: [3.0, 1.0],
    };
    let topo = Topology::default();
    // a newborn, a dying and a half-aged particle, and an empty slot far from them
    let x = [0.5, 0.0, 1.5, 0.0, 2.5, 0.0, 1.5, 0.8];
    let with_empty = render_aged(&x, Some(&[0.0, 1.0, 0.5, f32::NAN]), 2, &topo, &opts, &fit);
    let without = render_aged(&x[..6], Some(&[0.0, 1.0, 0.5]), 2, &topo, &opts, &fit);
    assert_eq!(with_empty, without, "an empty slot draws nothing");
    let count = |c: [u8; 3]| with_empty.rgb.chunks(3).filter(|p| *p == c).count();
    // a disc's inside is covered fully: the newborn is YOUNG exactly, the dying one OLD blended
    // at opacity 0.15 over white, the half-aged one the middle colour at opacity 0.575
    let over_white = |c: [u8; 3], a: f64| c.map(|k| (255.0 * (1.0 - a) + k as f64 * a).round() as u8);
    let dying = over_white(OLD, opacity(1.0));
    assert_eq!(dying, [233, 233, 235]);
    let half = over_white(colour(0.5), opacity(0.5));
    for (c, what) in [(YOUNG, "newborn"), (dying, "dying"), (half, "half-aged")] {
        // the disc of radius 6 covers about pi 5.5^2 ~ 95 pixels fully (88 here)
        assert!(count(c) >= 80, "{what}: {} pixels of {c:?}", count(c));
    }
    // without ages every particle is drawn plainly
    let plain = render_aged(&x[..6], None, 2, &topo, &opts, &fit);
    assert!(plain.rgb.chunks(3).filter(|p| *p == opts.point_color).count() >= 240);
}

#[test]
fn vtk_frames_are_point_clouds_of_the_alive_particles() {
    use stiffbench::output::visual::{write_visuals, FrameFormat, VisualOptions};
    let text = emitter_scene(120.0, "lifetime = 0.1\n")
        .replace("capacity = 100000", "capacity = 30")
        .replacen(
            "dim = 3\n",
            "dim = 3\n[[particle]]\nx = [0.0, 0.0, 1.0]\nmass = 1.0\nfixed = true\n",
            1,
        );
    let sc = scene(&text);
    let mut cfg = RunConfig::new("symplectic-euler", 0.01, 0.3);
    cfg.trajectory = true;
    cfg.every = 5;
    let o = simulate(&sc.system, sc.state.clone(), &cfg);
    let dir = std::env::temp_dir().join(format!("stiffbench-vtk-{}", std::process::id()));
    let frames = dir.join("frames");
    let vis = VisualOptions {
        frames: Some((frames.clone(), FrameFormat::Vtk)),
        gif: Some(dir.join("run.gif")),
        image: Some(dir.join("last.png")),
        ..Default::default()
    };
    write_visuals(&o, &sc.system, 3, &vis).unwrap();
    assert!(dir.join("run.gif").exists() && dir.join("last.png").exists());
    let rec = &o.record;
    let n = rec.ids.len() / rec.times.len();
    assert_eq!(rec.times.len(), 7);
    let mut sizes = std::collections::BTreeSet::new();
    for r in 0..rec.times.len() {
        let ids = &rec.ids[r * n..(r + 1) * n];
        let alive: Vec<u64> = ids.iter().copied().filter(|&i| i != NO_ID).collect();
        let text = std::fs::read_to_string(frames.join(format!("frame_{r:05}.vtk"))).unwrap();
        let points = format!("POINTS {} double", alive.len());
        assert!(text.contains(&points), "frame {r}: want {points}");
        // the ids in the file are those alive, in slot order; the fixed particle first, with id 0
        let after = text
            .split("SCALARS id unsigned_long 1\nLOOKUP_TABLE default\n")
            .nth(1)
            .unwrap();
        let got: Vec<u64> = after
            .lines()
            .take(alive.len())
            .map(|l| l.parse().unwrap())
            .collect();
        assert_eq!(got, alive, "frame {r}");
        assert_eq!(got[0], 0);
        sizes.insert(alive.len());
    }
    assert!(sizes.len() > 1, "the cloud changes size: {sizes:?}");
    std::fs::remove_dir_all(&dir).ok();
}
