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


def test_energy_laws_example(tmp_path):
    out = run_example("energy_laws", tmp_path)
    # the example prints each integrator's final energy ratio E(t_end)/E(0)
    ratios = dict(line.split()[:2] for line in out.splitlines() if line and not line.startswith("#"))
    assert float(ratios["explicit-euler"]) > 1.5        # gains energy
    assert float(ratios["implicit-euler"]) < 0.7        # loses it
    assert abs(float(ratios["velocity-verlet"]) - 1.0) < 0.01


def test_work_precision_example(tmp_path):
    out = run_example("work_precision", tmp_path)
    assert "velocity-verlet" in out


def test_readme_python_example():
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- python-example -->\s*```python\n(.*?)```", readme, re.S)
    assert m, "README.md has no python example block"
    code = m.group(1)
    assert len(code.strip().splitlines()) <= 6
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip()
