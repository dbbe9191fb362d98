"""stiffbench from Python: the Rust core of the stiffbench workbench as a module returning numpy arrays.

    import stiffbench
    r = stiffbench.run("scenes/oscillator.toml", integrator="bdf2", dt=0.01, t_end=1.0)
    r.t, r.x, r.v          # (T,), (T, N, 3), (T, N, 3) numpy arrays
    r.energy["total"]      # (T,) array; r.summary is summary.json's dict

Scenes are a path (str or os.PathLike) or TOML text (a str with a line break). Bad input raises
ValueError with the command line's message. See docs/python.md.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Tuple, Union

import numpy as np

from . import _native

__all__ = ["run", "load", "experiment", "integrators", "Result", "Sim", "State", "Experiment"]
__version__ = _native.__version__

Scene = Union[str, "os.PathLike[str]"]


def _scene_arg(scene: Scene) -> Tuple[str, bool]:
    """(text, is_text): a path, or TOML text when a str holds a line break."""
    if isinstance(scene, os.PathLike):
        return os.fspath(scene), False
    if not isinstance(scene, str):
        raise TypeError(f"scene must be a path or TOML text, not {type(scene).__name__}")
    return scene, "\n" in scene


def _toml_value(value: Any) -> str:
    """A Python value as the VALUE of --set KEY=VALUE (a TOML literal)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as a scene value")


def _set_list(set: Optional[Mapping[str, Any]]) -> List[str]:
    if set is None:
        return []
    if isinstance(set, (list, tuple)):
        # already KEY=VALUE strings, as on the command line
        return [str(s) for s in set]
    return [f"{k}={_toml_value(v)}" for k, v in set.items()]


def _option_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def _options(integrator, dt, t_end, options: Dict[str, Any]) -> List[Tuple[str, str]]:
    given = {"integrator": integrator, "dt": dt, "t_end": t_end}
    given.update(options)
    return [(k, _option_text(v)) for k, v in given.items() if v is not None]


class Result:
    """One run: the recorded states and energies as numpy arrays, and the summary.

    t: (T,) written times (s); x, v: (T, N, 3) particle positions and velocities (in 2D z = 0);
    bodies: (T, B, 13) rigid-body states (x, y, z, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz), or None
    when the scene has no rigid body; energy: dict of (T,) arrays named as energy.csv's columns
    (kinetic, potential, total, one per term, momenta); summary: summary.json's dict.
    """

    def __init__(self, raw: Dict[str, Any]):
        self.t: np.ndarray = raw["t"]
        self.x: np.ndarray = raw["x"]
        self.v: np.ndarray = raw["v"]
        self.bodies: Optional[np.ndarray] = raw["bodies"]
        table = raw["energy_table"]
        # column views of the (T, columns) table: no copies
        self.energy: Dict[str, np.ndarray] = {
            name: table[:, j] for j, name in enumerate(raw["energy_columns"]) if name != "t"
        }
        self.energy_table: np.ndarray = table
        self.summary: Dict[str, Any] = json.loads(raw["summary_json"])

    @property
    def status(self) -> str:
        return self.summary["status"]

    def __repr__(self) -> str:
        s = self.summary
        return (f"<stiffbench.Result {s['status']}: {s['steps']} steps of {s['dt']} s with "
                f"{s['integrator']}, x {self.x.shape}>")


def run(scene: Scene, integrator: Optional[str] = None, dt: Optional[float] = None,
        t_end: Optional[float] = None, set: Optional[Mapping[str, Any]] = None,
        force: Optional[Callable[[float, np.ndarray, np.ndarray], np.ndarray]] = None,
        **options: Any) -> Result:
    """Runs a scene as `stiffbench run` does and returns its records in memory.

    integrator, dt, t_end override the scene's [integrator] table; set holds dotted scene paths
    and values ({"spring.*.ks": 1e6}); options are the other flags of `stiffbench run` with `_`
    for `-`: every, stiffness, solver, parallel, rtol, atol, newton_tol, newton_atol,
    newton_rtol, newton_max_iter, constraints, contact, formulation.

    force: an optional callable force(t, x, v) -> f added to the scene's forces, for explicit
    integrators only; x, v and f are flat float64 arrays of the state's coordinates (dim numbers
    a particle). An exception it raises ends the run and is raised here.
    """
    text, is_text = _scene_arg(scene)
    return Result(_native.run(text, is_text, _set_list(set), _options(integrator, dt, t_end, options),
                              force))


class State(NamedTuple):
    """A state: time t (s), positions x and velocities v, (N, 3) arrays."""
    t: float
    x: np.ndarray
    v: np.ndarray


class Sim:
    """A scene stepped from Python (stiffbench.load): the same step pipeline and time schedule as
    `stiffbench run`, so its states equal the command line's trajectory bit for bit.

    particles, fixed, dofs, terms (list of (name, elements)), dim: what the scene holds (as
    `stiffbench check`); integrator, dt, t_end, n_steps: the run it describes; t, steps: where
    it is; diverged: why stepping stopped (None while it goes on).
    """

    def __init__(self, native: Any):
        self._sim = native

    def step(self, n: int = 1) -> int:
        """Takes n steps (the GIL released); returns how many were taken (fewer if it diverged)."""
        if n < 0:
            raise ValueError(f"step: n must be >= 0, found {n}")
        return self._sim.step(int(n))

    def run_to_end(self) -> int:
        """Steps to the scene's t_end; returns the number of steps taken."""
        return self.step(max(0, self._sim.n_steps - self._sim.steps))

    def state(self) -> State:
        """The state now: (t, x, v), x and v (N, 3) copies."""
        return State(*self._sim.state())

    def energy(self) -> Dict[str, float]:
        """Energies now (J): kinetic, potential, total and one per potential term."""
        return dict(self._sim.energy())

    @property
    def stats(self) -> Dict[str, Any]:
        return json.loads(self._sim.stats_json)

    def __getattr__(self, name: str) -> Any:
        if name in ("t", "steps", "n_steps", "dt", "t_end", "integrator", "dim", "particles",
                    "fixed", "dofs", "terms", "diverged", "file"):
            return getattr(self._sim, name)
        raise AttributeError(name)

    def __repr__(self) -> str:
        s = self._sim
        return (f"<stiffbench.Sim {s.file}: {s.particles} particles, {s.dofs} dofs, "
                f"{s.integrator} dt {s.dt}, t = {s.t} s>")


def load(scene: Scene, set: Optional[Mapping[str, Any]] = None, integrator: Optional[str] = None,
         dt: Optional[float] = None, t_end: Optional[float] = None,
         force: Optional[Callable[[float, np.ndarray, np.ndarray], np.ndarray]] = None,
         **options: Any) -> Sim:
    """Loads a scene to inspect it and step it from Python (sim.step(n), sim.state()); force as
    for run."""
    text, is_text = _scene_arg(scene)
    return Sim(_native.load(text, is_text, _set_list(set), _options(integrator, dt, t_end, options),
                            force))


def _cell(text: str) -> Any:
    """A results.csv field as a Python value: int, float, None for an empty field, else the text."""
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


class Experiment:
    """An experiment's results: results (list of dicts, one per run: results.csv's rows, ready for
    pandas.DataFrame), columns (their names), out (the folder written, or None when it was a
    temporary one)."""

    def __init__(self, results: List[Dict[str, Any]], columns: List[str], out: Optional[str]):
        self.results = results
        self.columns = columns
        self.out = out

    def __repr__(self) -> str:
        return f"<stiffbench.Experiment {len(self.results)} runs>"


def experiment(path: Scene, jobs: Optional[int] = None, out: Optional[Scene] = None,
               force: bool = False) -> Experiment:
    """Runs an experiment file as `stiffbench experiment` does. With out, its folder (results.csv,
    report.md, plots) is written there and kept; without, into a temporary folder, removed after
    its rows are read."""
    path = os.fspath(path)
    keep = out is not None
    folder = os.fspath(out) if keep else tempfile.mkdtemp(prefix="stiffbench-experiment-")
    try:
        target = folder if keep else os.path.join(folder, "out")
        _native.experiment(path, target, jobs, force)
        with open(os.path.join(target, "results.csv"), newline="") as f:
            reader = csv.DictReader(f)
            columns = list(reader.fieldnames or [])
            rows = [{k: _cell(v) for k, v in row.items()} for row in reader]
    finally:
        if not keep:
            shutil.rmtree(folder, ignore_errors=True)
    return Experiment(rows, columns, folder if keep else None)


def integrators() -> List[str]:
    """The integrator names, in `stiffbench list`'s order."""
    return list(_native.integrators())
