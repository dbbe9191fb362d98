"""Shared fixtures: the repository root, the command-line binary and small scenes."""
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# a 3D hanging chain of 4 particles (one fixed) on stiff springs, with drag: implicit steps,
# several terms, every particle coordinate moving
CHAIN = """
gravity = [0.0, 0.0, -9.81]
[integrator]
name = "implicit-euler"
dt = 0.01
t_end = 0.2
[[particle]]
x = [0.0, 0.0, 0.0]
mass = 1.0
fixed = true
[[particle]]
x = [0.1, 0.0, 0.0]
mass = 0.1
[[particle]]
x = [0.2, 0.05, 0.0]
mass = 0.1
[[particle]]
x = [0.3, 0.0, 0.02]
mass = 0.1
[[spring]]
a = 0
b = 1
ks = 1000.0
kd = 0.5
[[spring]]
a = 1
b = 2
ks = 1000.0
[[spring]]
a = 2
b = 3
ks = 1000.0
[[drag]]
kd = 0.01
"""


def binary() -> pathlib.Path:
    """The stiffbench binary: $STIFFBENCH_BIN, else target/release/stiffbench (cargo build --release),
    else $CARGO_TARGET_DIR/release/stiffbench."""
    candidates = []
    if os.environ.get("STIFFBENCH_BIN"):
        candidates.append(pathlib.Path(os.environ["STIFFBENCH_BIN"]))
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(pathlib.Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "stiffbench")
    candidates.append(ROOT / "target" / "release" / "stiffbench")
    for c in candidates:
        if c.is_file():
            return c
    raise RuntimeError("no stiffbench binary: run `cargo build --release` first (or set STIFFBENCH_BIN)")


def cli(*args, check=True):
    """Runs the binary; returns the CompletedProcess."""
    p = subprocess.run([str(binary()), *map(str, args)], capture_output=True, text=True, cwd=ROOT)
    if check and p.returncode != 0:
        raise AssertionError(f"stiffbench {' '.join(map(str, args))} exited {p.returncode}: {p.stderr}")
    return p


@pytest.fixture
def chain_file(tmp_path):
    p = tmp_path / "chain.toml"
    p.write_text(CHAIN)
    return p
