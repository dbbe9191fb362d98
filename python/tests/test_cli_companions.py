"""The command line's companions of the package: --trajectory none|npy and the .pvd index."""
import xml.etree.ElementTree as ET

import numpy as np

from conftest import cli


def test_pvd_indexes_the_vtk_frames_with_their_times(chain_file, tmp_path):
    out = tmp_path / "vtk"
    cli("run", chain_file, "--out", out, "--frames", "vtk", "--every", "5", "--trajectory", "npy")
    t = np.load(out / "t.npy")
    root = ET.parse(out / "frames" / "frame.pvd").getroot()
    assert root.get("type") == "Collection"
    sets = root.findall("./Collection/DataSet")
    # every recorded state is a frame: steps 0, 5, 10, 15, 20 of 0.01 s
    assert [float(d.get("timestep")) for d in sets] == list(t) and len(t) == 5
    assert t[-1] == 0.2
    for d in sets:
        assert (out / "frames" / d.get("file")).is_file()


def test_trajectory_none_writes_no_states(chain_file, tmp_path):
    out = tmp_path / "none"
    cli("run", chain_file, "--out", out, "--trajectory", "none")
    files = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert files == ["energy.csv", "summary.json"]
    # the energies are still every step's
    assert len((out / "energy.csv").read_text().splitlines()) == 1 + 21
