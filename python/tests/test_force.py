"""A force written in Python (explicit integrators): one call per force evaluation, the same
motion as the built-in spring it re-implements, errors raised from the run."""
import numpy as np
import pytest

import stiffbench
from conftest import ROOT

OSCILLATOR = ROOT / "experiments" / "scenes" / "oscillator.toml"
# the oscillator without its spring: the force comes from Python
FREE = """
dim = 2
[integrator]
name = "velocity-verlet"
dt = 0.01
t_end = 2.0
[[particle]]
x = [1.0, 0.0]
mass = 1.0
"""


def spring(t, x, v):
    return -x  # ks = 1 N/m to the origin


def test_python_spring_moves_as_the_built_in_one():
    py = stiffbench.run(FREE, force=spring)
    rust = stiffbench.run(str(OSCILLATOR), integrator="velocity-verlet", dt=0.01, t_end=2.0)
    assert py.status == "completed" and py.x.shape == rust.x.shape == (201, 1, 3)
    assert np.abs(py.x - rust.x).max() < 1e-13
    assert 1e-7 < np.abs(py.x[:, 0, 0] - np.cos(py.t)).max() < 1e-4  # x = cos t, order 2
    assert "python" not in py.energy  # no potential: no energy column


def test_one_call_per_force_evaluation():
    calls = []

    def counted(t, x, v):
        calls.append(t)
        assert x.dtype == np.float64 and x.shape == (2,) and v.shape == (2,)
        return -x

    r = stiffbench.run(FREE, force=counted, integrator="rk4", t_end=0.1)
    assert r.summary["steps"] == 10
    assert len(calls) == r.summary["stats"]["force_evals"] == 40  # rk4: 4 stages a step
    sim = stiffbench.load(FREE, force=counted, integrator="explicit-euler")
    calls.clear()
    assert sim.step(7) == 7 and len(calls) == 7
    assert calls[0] == 0.0 and calls[-1] == pytest.approx(0.06)


def test_errors_of_a_python_force():
    with pytest.raises(ValueError, match="explicit integrators only"):
        stiffbench.run(FREE, force=spring, integrator="implicit-euler")

    def broken(t, x, v):
        if t > 0.05:
            raise ZeroDivisionError("inside the force")
        return -x

    with pytest.raises(ZeroDivisionError, match="inside the force"):
        stiffbench.run(FREE, force=broken)
    with pytest.raises(ValueError, match="returned 3 numbers, the state has 2"):
        stiffbench.run(FREE, force=lambda t, x, v: np.zeros(3))
    sim = stiffbench.load(FREE, force=broken)
    with pytest.raises(ZeroDivisionError):
        sim.step(100)
    assert sim.diverged is not None  # the step that failed ended the stepping
