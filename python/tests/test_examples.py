"""The examples and the README's Python example run."""
import pathlib
import re
import subprocess
import sys

from conftest import ROOT

EXAMPLES = ROOT / "python" / "examples"


def run_example(name, tmp_path):
    out = tmp_path / (name + ".png")
    p = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py"), "--out", str(out), "--quick"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == 0, p.stderr
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return p.stdout


def rows(out):
    """The example's printed table: {integrator: [columns after the name]}."""
    return {line.split()[0]: line.split()[1:] for line in out.splitlines()
            if line.strip() and not line.startswith("#")}


def test_energy_laws_example(tmp_path):
    # --quick: 100 steps of 0.1 s; the example prints E(t_end)/E(0) and the closed-form law
    r = rows(run_example("energy_laws", tmp_path))
    assert len(r) == 8
    ee, ie, mid = (float(r[k][0]) for k in ("explicit-euler", "implicit-euler", "implicit-midpoint"))
    assert abs(ee / 1.01 ** 100 - 1) < 1e-10            # gains (1 + h^2) a step
    assert abs(ie * 1.01 ** 100 - 1) < 1e-10            # loses it
    assert abs(mid - 1.0) < 1e-12                       # keeps E
    assert abs(float(r["velocity-verlet"][0]) - 1.0) < 0.01   # a bounded modified energy
    assert abs(float(r["symplectic-euler"][0]) - 1.0) < 0.06


def test_work_precision_example(tmp_path):
    r = rows(run_example("work_precision", tmp_path))
    assert set(r) == {"velocity-verlet", "rk4", "implicit-euler", "bdf2"}
    err = {k: float(v[1]) for k, v in r.items()}
    # at the smallest step (1e-4 s, 500 steps to 0.05 s): rk4 (order 4) beats velocity-verlet
    # (order 2), which beats the first-order implicit Euler
    assert err["rk4"] < err["velocity-verlet"] < err["implicit-euler"] < 1e-4
    assert int(r["rk4"][0]) == 4 * 500 and int(r["velocity-verlet"][0]) == 500 + 1


def test_readme_python_example():
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- python-example -->\s*```python\n(.*?)```", readme, re.S)
    assert m, "README.md has no python example block"
    code = m.group(1)
    assert len(code.strip().splitlines()) <= 6
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip()
