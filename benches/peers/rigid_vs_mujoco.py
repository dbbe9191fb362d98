#!/usr/bin/env python3
"""stiffbench against MuJoCo on the three rigid-body models of issue 13, in one run.

For each model (the free top, the hinged bar, the chain of 20 capsules: benches/peers/README.md,
"The MuJoCo comparison geometry") and each step, runs MuJoCo's integrators (mujoco_rigid.py) and
stiffbench's (`target/release/stiffbench run SCENE --integrator I --dt H --t-end T --out TMP`,
reading TMP/summary.json and TMP/energy.csv and, for the bar, TMP/bodies.csv), and prints one
table side by side: max |E - E0| and E_end - E0 (J), the hinged bar's period (s, zero crossings of
its centre of mass's x), and the median wall time per step over `--repeats` runs (stiffbench's
summary.json `wall_s` / steps: the stepping loop, setup excluded; MuJoCo's rollout / steps).

A scene file that does not exist is skipped with a message (both sides). stiffbench's output goes
to fresh temporary folders, removed after reading.

Usage (from the repository's root, after `cargo build --release` and `bash benches/peers/setup.sh`):
    .peer-venv/bin/python benches/peers/rigid_vs_mujoco.py [--models ...] [--dts 1e-3 1e-4]
        [--stiffbench rk4 symplectic-euler implicit-euler implicit-midpoint rigid-splitting]
        [--mujoco Euler RK4 implicitfast] [--repeats 3] [--no-timing] [--json OUT.json]
"""

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import mujoco_rigid  # noqa: E402

SCENES = {
    "rigid-top": "experiments/scenes/rigid-top.toml",
    "hinged-bar": "experiments/scenes/hinged-bar.toml",
    "capsule-chain-20": "experiments/scenes/capsule-chain-20.toml",
}


def stiffbench_once(binary, scene, integrator, dt, t_end, want_period, timed=False):
    """One stiffbench run: its summary, energy drift, and (for the bar) period.

    bodies.csv holds the recorded states, so the bar's run records them (`--trajectory csv`);
    a timed run (`timed`) records only the first and last states (`--every` the run's steps), as
    MuJoCo's timed rollouts compute no energy: its wall time is the steps alone.
    """
    tmp = tempfile.mkdtemp(prefix="rigid-vs-mujoco-")
    out = os.path.join(tmp, "run")
    try:
        cmd = [binary, "run", scene, "--integrator", integrator, "--dt", repr(dt), "--t-end",
               repr(t_end), "--trajectory", "csv" if want_period else "none", "--out", out]
        if timed:
            cmd += ["--every", str(int(round(t_end / dt)) + 1)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        summary_path = os.path.join(out, "summary.json")
        if not os.path.exists(summary_path):
            return dict(status="error", reason=(p.stderr or p.stdout).strip().splitlines()[-1:])
        with open(summary_path) as f:
            s = json.load(f)
        res = dict(status=s["status"], reason=s.get("reason"), steps=s["steps"], wall_s=s["wall_s"])
        e = []
        with open(os.path.join(out, "energy.csv")) as f:
            for row in csv.DictReader(f):
                e.append(float(row["total"]))
        if e:
            de = [v - e[0] for v in e]
            res.update(E0=e[0], max_abs_drift=max(abs(v) for v in de), end_drift=de[-1],
                       summary_max_abs_drift=s["energy"]["max_abs_drift"])
        if want_period and os.path.exists(os.path.join(out, "bodies.csv")):
            res["period"] = bar_period(os.path.join(out, "bodies.csv"))
        return res
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def bar_period(path):
    """The period (s) from the zero crossings of body 0's centre x in bodies.csv (its `t` column:
    the rows are the recorded steps), or None."""
    ts, xs = [], []
    with open(path) as f:
        for row in csv.DictReader(f):
            if row["body"] == "0":
                ts.append(float(row["t"]))
                xs.append(float(row["x"]))
    if len(xs) < 3:
        return None
    import numpy as np

    t, x = np.array(ts), np.array(xs)
    s = np.signbit(x)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    if len(idx) < 3:
        return None
    tc = t[idx] + (t[idx + 1] - t[idx]) * x[idx] / (x[idx] - x[idx + 1])
    return float(2.0 * (tc[-1] - tc[0]) / (len(tc) - 1))


def stiffbench_side(binary, scene, integrator, dt, t_end, repeats, want_period):
    r = stiffbench_once(binary, scene, integrator, dt, t_end, want_period)
    if r["status"] == "completed" and repeats > 0:
        walls = [
            stiffbench_once(binary, scene, integrator, dt, t_end, False, timed=True)["wall_s"]
            for _ in range(repeats)
        ]
        r["wall_per_step_s"] = statistics.median(walls) / max(r["steps"], 1)
    return r


def fmt(v, spec):
    width = int(spec.split(".")[0])
    return format(v, spec) if isinstance(v, (int, float)) else "-".rjust(width)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--dts", nargs="+", type=float, default=[1e-3, 1e-4])
    ap.add_argument("--stiffbench", nargs="+",
                    default=["rk4", "symplectic-euler", "implicit-euler", "implicit-midpoint", "rigid-splitting"])
    ap.add_argument("--mujoco", nargs="+", default=["Euler", "RK4", "implicitfast"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--binary", default="target/release/stiffbench")
    ap.add_argument("--json", help="write every result here (a new file)")
    a = ap.parse_args(argv)
    if not os.path.exists(a.binary):
        sys.exit(f"{a.binary} not found: run cargo build --release first")
    print(f"MuJoCo {mujoco_rigid.mujoco.__version__}")
    mujoco_rigid.check_inertia()
    rows = []
    for name in a.models:
        scene = SCENES[name]
        if not os.path.exists(scene):
            print(f"skipped {name}: {scene} does not exist on this branch")
            continue
        t_end = mujoco_rigid.MODELS[name]["t_end"]
        bar = name == "hinged-bar"
        for dt in a.dts:
            for integ in a.mujoco:
                r = mujoco_rigid.energy_run(name, dt, integ)
                if not a.no_timing:
                    r.update(mujoco_rigid.timed_runs(name, dt, integ, a.repeats))
                rows.append(dict(model=name, dt=dt, code="mujoco", integrator=integ, status="completed", **r))
            for integ in a.stiffbench:
                r = stiffbench_side(a.binary, scene, integ, dt, t_end, 0 if a.no_timing else a.repeats, bar)
                rows.append(dict(model=name, dt=dt, code="stiffbench", integrator=integ, **r))
            print_table([r for r in rows if r["model"] == name and r["dt"] == dt], name, dt, bar)
    if bar_rows := [r for r in rows if r["model"] == "hinged-bar"]:
        bp = mujoco_rigid.bar_periods()
        print(f"hinged bar closed-form period: small-amplitude {bp['small_amplitude']:.6f} s, "
              f"at 0.5 rad {bp['amplitude_0_5']:.6f} s ({len(bar_rows)} runs above)")
    if a.json:
        with open(a.json, "x") as f:
            json.dump(rows, f, indent=1)
        print(f"wrote {a.json}")


def print_table(rows, name, dt, bar):
    print(f"\n{name}, dt = {dt:g} s")
    head = f"  {'code':10s} {'integrator':20s} {'max|E-E0| J':>12s} {'E_end-E0 J':>12s}"
    head += f" {'period s':>10s}" if bar else ""
    print(head + f" {'us/step':>9s}  status")
    for r in rows:
        line = f"  {r['code']:10s} {r['integrator']:20s} {fmt(r.get('max_abs_drift'), '12.3e')} "
        line += f"{fmt(r.get('end_drift'), '12.3e')}"
        line += f" {fmt(r.get('period'), '10.6f')}" if bar else ""
        us = r.get("wall_per_step_s")
        line += f" {fmt(None if us is None else 1e6 * us, '9.2f')}  {r['status']}"
        if r["status"] != "completed":
            line += f" ({r.get('reason')})"
        print(line, flush=True)


if __name__ == "__main__":
    main()
