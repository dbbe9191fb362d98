"""Work-precision on the stiff hanging chain, from Python: error at t_end against force
evaluations for each integrator and step, from `stiffbench.experiment` (the rows of results.csv).

    python work_precision.py [--out work_precision.png] [--quick]

Prints one line per integrator: its name and (cost, error) of its most accurate completed run.
The reference is rk45 at rtol = 1e-11, as in experiments/work-precision.toml.
"""
import argparse
import collections
import pathlib
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import stiffbench  # noqa: E402

SCENES = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "scenes"
EXPERIMENT = """
name = "work-precision-py"
scene = "{scene}"
integrators = {integrators}
dt = {dts}
t_end = {t_end}
rtol = 1e-6

[reference]
integrator = "rk45"
rtol = 1e-11
dt = 1e-4
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="work_precision.png")
    ap.add_argument("--quick", action="store_true", help="fewer integrators and steps, t_end = 0.05 s")
    ap.add_argument("--jobs", type=int, default=None)
    args = ap.parse_args()
    if args.quick:
        integrators = ["velocity-verlet", "rk4", "implicit-euler", "bdf2"]
        dts, t_end = [1e-3, 3e-4, 1e-4], 0.05
    else:
        integrators = ["symplectic-euler", "velocity-verlet", "rk4", "rk45", "implicit-euler",
                       "implicit-euler-linearized", "implicit-midpoint", "bdf2"]
        dts, t_end = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5], 0.2
    with tempfile.TemporaryDirectory() as d:
        path = pathlib.Path(d) / "wp.toml"
        path.write_text(EXPERIMENT.format(scene=(SCENES / "chain.toml").as_posix(),
                                          integrators=integrators, dts=dts, t_end=t_end)
                        .replace("'", '"'))
        e = stiffbench.experiment(path, jobs=args.jobs)
    curves = collections.defaultdict(list)
    for row in e.results:
        if row["status"] == "completed" and row["error"] is not None and row["error"] > 0:
            curves[row["integrator"]].append((row["force_evals"], row["error"]))
    fig, ax = plt.subplots(figsize=(8, 5))
    print("# integrator  force_evals  error (most accurate completed run)")
    for name in integrators:
        pts = sorted(curves.get(name, []))
        if not pts:
            print(f"{name} - - (no completed run)")
            continue
        cost, err = min(pts, key=lambda p: p[1])
        print(f"{name} {cost} {err:.3e}")
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-", label=name)
    ax.set_xlabel("force evaluations")
    ax.set_ylabel("error at t_end (m)")
    ax.set_title("Work-precision, stiff hanging chain (ks = 1e4 N/m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)


if __name__ == "__main__":
    main()
