"""stiffbench.experiment: results rows, with numbers that follow the integrators' orders."""
import math

import stiffbench
from conftest import ROOT

EXPERIMENT = """
name = "py-orders"
scene = "{scene}"
integrators = ["velocity-verlet", "explicit-euler"]
dt = [0.02, 0.01]
t_end = 2.0

[reference]
closed_form = "harmonic-oscillator"
"""


def test_experiment_rows_show_the_orders(tmp_path):
    f = tmp_path / "exp.toml"
    f.write_text(EXPERIMENT.format(scene=ROOT / "experiments" / "scenes" / "oscillator.toml"))
    e = stiffbench.experiment(f, jobs=1)
    assert e.out is None
    assert len(e.results) == 4
    for col in ["integrator", "dt", "status", "steps", "wall_s", "error", "energy_max_rel_drift"]:
        assert col in e.columns
    err = {(r["integrator"], r["dt"]): r["error"] for r in e.results}
    assert all(r["status"] == "completed" for r in e.results)
    # halving dt divides the error by 2^order
    vv = err[("velocity-verlet", 0.02)] / err[("velocity-verlet", 0.01)]
    ee = err[("explicit-euler", 0.02)] / err[("explicit-euler", 0.01)]
    assert 3.5 < vv < 4.5, vv
    assert 1.7 < ee < 2.3, ee
    # kept when out is given
    kept = stiffbench.experiment(f, jobs=1, out=tmp_path / "kept")
    assert (tmp_path / "kept" / "results.csv").exists() and len(kept.results) == 4
