"""stiffbench.run and stiffbench.load against the command line and closed forms."""
import json
import math

import numpy as np
import pytest

import stiffbench
from conftest import CHAIN, ROOT, cli

OSCILLATOR = ROOT / "experiments" / "scenes" / "oscillator.toml"


def read_trajectory_csv(path, n):
    """trajectory.csv as (T,) times and (T, N, 3) positions and velocities."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    t = data[::n, 0]
    return t, data[:, 2:5].reshape(-1, n, 3), data[:, 5:8].reshape(-1, n, 3)


def test_python_steps_equal_the_command_line_bit_for_bit(chain_file, tmp_path):
    out = tmp_path / "run"
    cli("run", chain_file, "--out", out)
    t_csv, x_csv, v_csv = read_trajectory_csv(out / "trajectory.csv", 4)
    # stepping from Python, one step at a time
    sim = stiffbench.load(chain_file)
    xs, vs, ts = [], [], []
    s = sim.state()
    ts.append(s.t), xs.append(s.x), vs.append(s.v)
    while sim.steps < sim.n_steps:
        assert sim.step(1) == 1
        s = sim.state()
        ts.append(s.t), xs.append(s.x), vs.append(s.v)
    assert sim.diverged is None
    # against the command line's x.npy, v.npy, t.npy (--trajectory npy) and trajectory.csv
    npy = tmp_path / "npy"
    cli("run", chain_file, "--out", npy, "--trajectory", "npy")
    assert np.array_equal(np.stack(xs), np.load(npy / "x.npy"))
    assert np.array_equal(np.stack(vs), np.load(npy / "v.npy"))
    assert np.array_equal(np.array(ts), np.load(npy / "t.npy"))
    assert np.array_equal(np.array(ts), t_csv)
    assert np.array_equal(np.stack(xs), x_csv)
    assert np.array_equal(np.stack(vs), v_csv)
    # the whole run from Python
    r = stiffbench.run(chain_file)
    assert r.x.shape == (21, 4, 3)
    assert np.array_equal(r.t, t_csv) and np.array_equal(r.x, x_csv) and np.array_equal(r.v, v_csv)
    # the particles moved: the comparison is not of a state with itself
    assert np.abs(r.x[-1] - r.x[0]).max() > 1e-3


def test_npy_output_equals_the_arrays(chain_file, tmp_path):
    out = tmp_path / "npy"
    cli("run", chain_file, "--out", out, "--trajectory", "npy", "--integrator", "bdf2", "--every", "3")
    assert not (out / "trajectory.csv").exists()
    r = stiffbench.run(chain_file, integrator="bdf2", every=3)
    x, v, t = (np.load(out / f"{k}.npy") for k in ("x", "v", "t"))
    # steps 0, 3, ..., 18 and the last one, 20
    assert x.dtype == np.float64 and x.shape == (8, 4, 3) and t.shape == (8,)
    assert np.array_equal(x, r.x) and np.array_equal(v, r.v) and np.array_equal(t, r.t)
    assert t[-1] == pytest.approx(0.2)


def test_summary_equals_summary_json(tmp_path):
    out = tmp_path / "osc"
    cli("run", OSCILLATOR, "--out", out, "--integrator", "velocity-verlet", "--dt", "0.05")
    want = json.loads((out / "summary.json").read_text())
    r = stiffbench.run(str(OSCILLATOR), integrator="velocity-verlet", dt=0.05)
    got = r.summary
    for d in (want, got):
        d.pop("wall_s"), d.pop("setup_s")
        # the commit each artifact was built at (binary and module may be built at different ones)
        d["provenance"].pop("git_commit")
    assert got == want
    assert got["steps"] == 200 and got["status"] == "completed"


def test_oscillator_follows_its_closed_form_and_energy_columns():
    # x(t) = (cos t, 0); velocity-verlet's error is O(dt^2)
    r = stiffbench.run(str(OSCILLATOR), integrator="velocity-verlet", dt=0.01, t_end=2.0)
    assert r.x.shape == (201, 1, 3)
    assert np.all(r.x[:, 0, 2] == 0.0) and np.all(r.v[:, 0, 2] == 0.0)  # 2D: z = 0
    err = np.abs(r.x[:, 0, 0] - np.cos(r.t)).max()
    assert 1e-7 < err < 1e-4
    e = r.energy
    assert set(["kinetic", "potential", "total", "spring"]) <= set(e)
    assert np.allclose(e["kinetic"] + e["potential"], e["total"], rtol=0, atol=1e-15)
    assert abs(e["total"] - 0.5).max() < 1e-4
    # explicit Euler gains energy: E_n = E_0 (1 + dt^2)^n for this oscillator
    r = stiffbench.run(str(OSCILLATOR), integrator="explicit-euler", dt=0.1, t_end=1.0)
    assert r.energy["total"][-1] == pytest.approx(0.5 * 1.01 ** 10, rel=1e-12)


def test_scene_as_text_and_overrides():
    text = CHAIN
    a = stiffbench.run(text, integrator="symplectic-euler", dt=0.001, t_end=0.5,
                       set={"spring.*.ks": 10.0})
    b = stiffbench.run(text, integrator="symplectic-euler", dt=0.001, t_end=0.5)
    assert a.summary["provenance"]["scene"] == "<string>"
    assert a.summary["provenance"]["overrides"] == ["spring.*.ks=10.0"]
    assert a.status == b.status == "completed"
    # the chain (0.32 m long) swings down from the horizontal: on springs of 1000 N/m its end
    # stays within a few static stretches (m g / ks = 1 mm) of its length from the fixed top;
    # on springs of 10 N/m (static stretch 0.1 m a spring, more when swinging) it reaches far lower
    reach = lambda r: np.linalg.norm(r.x[:, 3] - r.x[:, 0], axis=1).max()
    assert 0.32 < reach(b) < 0.36
    assert reach(a) > 0.6
    assert a.x[:, 3, 2].min() < b.x[:, 3, 2].min() - 0.3


def test_load_inspects_like_check():
    sim = stiffbench.load(CHAIN)
    assert (sim.particles, sim.fixed, sim.dofs, sim.dim) == (4, 1, 9, 3)
    assert dict(sim.terms)["spring"] == 3
    assert sim.integrator == "implicit-euler" and sim.dt == 0.01 and sim.n_steps == 20
    e0 = sim.energy()
    assert e0["kinetic"] == 0.0
    assert e0["total"] == pytest.approx(e0["potential"])
    sim.step(5)
    assert sim.steps == 5 and sim.t == pytest.approx(0.05)
    assert sim.stats["force_evals"] > 0
    assert sim.energy()["kinetic"] > 0.0


def test_bodies_is_none_without_rigid_bodies(chain_file):
    assert stiffbench.run(chain_file, t_end=0.02).bodies is None


def test_arrays_are_not_copied(chain_file):
    r = stiffbench.run(chain_file, t_end=0.05)
    # x is a reshaped view of the buffer the Rust record was moved into
    assert r.x.base is not None and r.x.flags["C_CONTIGUOUS"]
    # the energy columns are views of one table
    assert np.shares_memory(r.energy["total"], r.energy_table)


RIGID = ROOT / "experiments" / "scenes" / "rigid-bodies.toml"


def test_bodies_equal_bodies_csv(tmp_path):
    # the (T, B, 13) bodies are the command line's bodies.csv rows (world-frame angular velocity,
    # the body's own frame), to the digits the CSV keeps
    out = tmp_path / "rigid"
    cli("run", RIGID, "--out", out, "--t-end", "0.2")
    rows = np.loadtxt(out / "bodies.csv", delimiter=",", skiprows=1)
    r = stiffbench.run(RIGID, t_end=0.2)
    nb = int(rows[:, 1].max()) + 1
    assert r.bodies.shape == (len(r.t), nb, 13)
    assert np.allclose(r.bodies.reshape(-1, 13), rows[:, 2:], rtol=1e-12, atol=1e-12)
    q = r.bodies[:, :, 3:7]
    assert np.allclose(np.linalg.norm(q, axis=2), 1.0, atol=1e-12)
