"""Bad input raises ValueError with the command line's message."""
import pytest

import stiffbench
from conftest import CHAIN, ROOT, cli

OSCILLATOR = ROOT / "experiments" / "scenes" / "oscillator.toml"


def cli_message(*args):
    p = cli("run", *args, check=False)
    assert p.returncode == 2
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("stiffbench: ")
    return line[len("stiffbench: "):]


def test_bad_dt_has_the_cli_message(tmp_path):
    want = cli_message(OSCILLATOR, "--dt", "-0.1", "--out", tmp_path / "o")
    with pytest.raises(ValueError) as e:
        stiffbench.run(str(OSCILLATOR), dt=-0.1)
    assert str(e.value) == want
    assert "--dt" in want and str(OSCILLATOR) in want


def test_unknown_integrator_has_the_cli_message(tmp_path):
    want = cli_message(OSCILLATOR, "--integrator", "leapfrog", "--out", tmp_path / "o")
    with pytest.raises(ValueError) as e:
        stiffbench.run(str(OSCILLATOR), integrator="leapfrog")
    assert str(e.value) == want


def test_bad_set_and_unknown_key(tmp_path):
    want = cli_message(OSCILLATOR, "--set", "spring.0.ks=-1", "--out", tmp_path / "o")
    with pytest.raises(ValueError) as e:
        stiffbench.run(str(OSCILLATOR), set={"spring.0.ks": -1})
    assert str(e.value) == want
    with pytest.raises(ValueError, match=r"<string>: .*stiffnes"):
        stiffbench.load(CHAIN.replace("kd = 0.5", "stiffnes = 0.5"))


def test_missing_file_and_bad_options():
    with pytest.raises(ValueError, match="cannot read the scene"):
        stiffbench.run("no/such/scene.toml")
    with pytest.raises(ValueError, match="unknown option 'tolerance'"):
        stiffbench.run(str(OSCILLATOR), tolerance=1e-3)
    with pytest.raises(ValueError, match="stiffness: unknown value 'soft'"):
        stiffbench.run(str(OSCILLATOR), stiffness="soft")
    with pytest.raises(ValueError):
        stiffbench.experiment(ROOT / "no-such-experiment.toml")
