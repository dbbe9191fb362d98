#!/usr/bin/env python3
"""Peer: the three rigid-body comparison models of issue 13 in MuJoCo.

The models are built here from MJCF strings, exactly as benches/peers/README.md ("The MuJoCo
comparison geometry") states them; stiffbench's side is experiments/scenes/rigid-top.toml,
hinged-bar.toml and capsule-chain-20.toml. Each model runs with MuJoCo's Euler (semi-implicit),
RK4 and implicitfast integrators at each step, contacts disabled, and reports

- the energy drift: max |E(t) - E(0)| over the run and E(t_end) - E(0) (MuJoCo's own energy,
  the `energy` flag: data.energy = [potential, kinetic], evaluated by mj_forward after each step;
  this run is not timed);
- the wall time per step: the median over `--repeats` timed runs of the whole trajectory, each
  one call of mujoco.rollout (the steps in C, the energy flag off), divided by the steps;
- for the hinged bar, the period from the zero crossings of the centre of mass's x (the angle's
  zero crossings), beside the small-amplitude closed form 2 pi sqrt(I_pivot/(m g d)) and the
  large-amplitude one 4 sqrt(I_pivot/(m g d)) K(sin^2(theta0/2)).

It also checks that MuJoCo's inertia of the box bodies and of the capsule equals the closed form
computed here (printed), and stops if not.

Usage (from the repository's root, after `bash benches/peers/setup.sh`):
    .peer-venv/bin/python benches/peers/mujoco_rigid.py [--models rigid-top hinged-bar capsule-chain-20]
        [--dts 1e-3 1e-4] [--integrators Euler RK4 implicitfast] [--repeats 3] [--json OUT.json]
        [--no-timing]
"""

import argparse
import json
import math
import statistics
import sys
import time

import mujoco
import numpy as np

G = 9.81

# ---------------------------------------------------------------------------------------------
# closed-form inertia (principal moments in the body frame, kg m^2)


def box_inertia(m, edges):
    a, b, c = edges
    return np.array([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12.0


def capsule_inertia(m, r, h):
    """Uniform capsule: a cylinder of radius r, length h along z, and two hemispherical caps.

    Masses by volume: m_cyl = m V_cyl / V, m_sph = m V_sph / V (the two caps are one sphere).
    I_z = m_cyl r^2/2 + 2 m_sph r^2/5; I_x = I_y = m_cyl (3 r^2 + h^2)/12 + 2 m_sph r^2/5
    + m_sph (h^2/4 + 3 h r/8) (each cap's own inertia about its flat face's centre is that of
    half a sphere, moved to the capsule's centre by the parallel-axis theorem through the cap's
    centre of mass at 3 r/8 from its face).
    """
    v_cyl = math.pi * r * r * h
    v_sph = 4.0 / 3.0 * math.pi * r**3
    m_cyl = m * v_cyl / (v_cyl + v_sph)
    m_sph = m - m_cyl
    i_sph = 2.0 * m_sph * r * r / 5.0
    ix = m_cyl * (3 * r * r + h * h) / 12.0 + i_sph + m_sph * (h * h / 4.0 + 3.0 * h * r / 8.0)
    iz = m_cyl * r * r / 2.0 + i_sph
    return np.array([ix, ix, iz])


# ---------------------------------------------------------------------------------------------
# the three models

TOP_EDGES = (1.0, 2.0, 3.0)
TOP_OMEGA = (0.2, 4.0, 0.2)
BAR_EDGES = (0.02, 0.02, 1.0)
BAR_THETA0 = 0.5
CAP_R, CAP_H, CAP_M, CAP_N = 0.02, 0.1, 0.1, 20


def option(dt, integrator, gravity):
    return (
        f'<option timestep="{dt!r}" integrator="{integrator}" gravity="{gravity}">'
        '<flag contact="disable" energy="enable"/></option>'
    )


def top_xml(dt, integrator):
    hx, hy, hz = (e / 2 for e in TOP_EDGES)
    return f"""<mujoco model="rigid-top">{option(dt, integrator, "0 0 0")}
<worldbody><body name="top" pos="0 0 0"><freejoint/>
<geom type="box" size="{hx} {hy} {hz}" mass="1"/></body></worldbody></mujoco>"""


def bar_xml(dt, integrator):
    hx, hy, hz = (e / 2 for e in BAR_EDGES)
    # the body frame at the pivot (world origin), the bar hanging along -z below it
    return f"""<mujoco model="hinged-bar">{option(dt, integrator, f"0 0 {-G}")}
<worldbody><body name="bar" pos="0 0 0">
<joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0"/>
<geom type="box" size="{hx} {hy} {hz}" pos="0 0 {-hz}" mass="1"/></body></worldbody></mujoco>"""


def chain_xml(dt, integrator):
    half = CAP_H / 2 + CAP_R  # centre to tip: 0.07 m
    c = math.cos(math.pi / 4)
    body = ""
    for k in reversed(range(CAP_N)):
        # capsule 0 in the world at x = 0.07, turned so that body z is world x; each next one
        # one capsule length further along its parent's z axis, not turned relative to it
        pos = f"{half} 0 0" if k == 0 else f"0 0 {2 * half}"
        quat = f' quat="{c!r} 0 {c!r} 0"' if k == 0 else ""
        body = (
            f'<body name="c{k}" pos="{pos}"{quat}><joint type="ball" pos="0 0 {-half}"/>'
            f'<geom type="capsule" size="{CAP_R} {CAP_H / 2}" mass="{CAP_M}"/>{body}</body>'
        )
    return f"""<mujoco model="capsule-chain-20">{option(dt, integrator, f"0 0 {-G}")}
<worldbody>{body}</worldbody></mujoco>"""


def top_init(m, d):
    d.qpos[:] = [0, 0, 0, 1, 0, 0, 0]
    d.qvel[:] = [0, 0, 0, *TOP_OMEGA]  # free joint: angular velocity in the body frame = world at q = 1


def bar_init(m, d):
    d.qpos[0] = BAR_THETA0


def chain_init(m, d):
    mujoco.mj_resetData(m, d)


MODELS = {
    "rigid-top": dict(xml=top_xml, init=top_init, t_end=30.0),
    "hinged-bar": dict(xml=bar_xml, init=bar_init, t_end=10.0),
    "capsule-chain-20": dict(xml=chain_xml, init=chain_init, t_end=2.0),
}


def build(name, dt, integrator):
    m = mujoco.MjModel.from_xml_string(MODELS[name]["xml"](dt, integrator))
    d = mujoco.MjData(m)
    MODELS[name]["init"](m, d)
    mujoco.mj_forward(m, d)
    return m, d


def world_inertia(m, b):
    """The body's inertia tensor in its body frame (from MuJoCo's principal moments and iquat)."""
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, m.body_iquat[b])
    r = r.reshape(3, 3)
    return r @ np.diag(m.body_inertia[b]) @ r.T


def check_inertia():
    """MuJoCo's inertia against the closed forms; returns the report (raises on a mismatch)."""
    out = {}
    for name, b, want in [
        ("rigid-top", 1, box_inertia(1.0, TOP_EDGES)),
        ("hinged-bar", 1, box_inertia(1.0, BAR_EDGES)),
        ("capsule-chain-20", 1, capsule_inertia(CAP_M, CAP_R, CAP_H)),
    ]:
        m, _ = build(name, 1e-3, "RK4")
        got = world_inertia(m, b)
        err = float(np.max(np.abs(got - np.diag(want))) / np.max(want))
        out[name] = dict(
            closed_form=want.tolist(),
            mujoco=np.diag(got).tolist(),
            mujoco_mass=float(m.body_mass[b]),
            rel_error=err,
        )
        print(
            f"inertia {name:17s} closed form {np.array2string(want, precision=12)}  "
            f"MuJoCo {np.array2string(np.diag(got), precision=12)}  rel. error {err:.1e}  "
            f"mass {m.body_mass[b]}"
        )
        if err > 1e-12 or abs(m.body_mass[b] - (CAP_M if name.startswith("capsule") else 1.0)) > 1e-15:
            raise SystemExit(f"{name}: MuJoCo's inertia differs from the closed form")
    return out


def describe_start():
    """Prints the initial poses (they must be the shared geometry's)."""
    m, d = build("hinged-bar", 1e-3, "RK4")
    com = d.xipos[1]
    print(f"hinged bar at t = 0: centre of mass {np.array2string(com, precision=9)}, quat {d.xquat[1]}")
    m, d = build("capsule-chain-20", 1e-3, "RK4")
    for k in (0, 1, CAP_N - 1):
        print(f"capsule {k}: centre {np.array2string(d.xipos[k + 1], precision=9)}, quat {d.xquat[k + 1]}")
    m, d = build("rigid-top", 1e-3, "RK4")
    print(f"top: E0 = {d.energy.sum():.12g} J")


# ---------------------------------------------------------------------------------------------
# runs


def energy_run(name, dt, integrator):
    """One untimed run with the energy evaluated after every step: (E - E0 series stats, com x)."""
    m, d = build(name, dt, integrator)
    n = int(round(MODELS[name]["t_end"] / dt))
    e = np.empty(n + 1)
    x = np.empty(n + 1)
    e[0] = d.energy[0] + d.energy[1]
    x[0] = d.xipos[1][0]
    for k in range(1, n + 1):
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)  # the energy and poses at the new state (no contacts: no warmstart)
        e[k] = d.energy[0] + d.energy[1]
        x[k] = d.xipos[1][0]
    de = e - e[0]
    res = dict(
        steps=n,
        E0=float(e[0]),
        max_abs_drift=float(np.max(np.abs(de))),
        end_drift=float(de[-1]),
        finite=bool(np.all(np.isfinite(e))),
    )
    if name == "hinged-bar":
        res["period"] = period(x, dt)
    return res


def period(x, dt):
    """Mean period from the zero crossings of x(t) (linear interpolation), or None."""
    s = np.signbit(x)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    if len(idx) < 3:
        return None
    t = (idx + x[idx] / (x[idx] - x[idx + 1])) * dt
    return float(2.0 * (t[-1] - t[0]) / (len(t) - 1))


def timed_runs(name, dt, integrator, repeats):
    """Median wall seconds per step over `repeats` rollouts of the whole run (energy flag off)."""
    m, d = build(name, dt, integrator)
    m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    n = int(round(MODELS[name]["t_end"] / dt))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    try:
        from mujoco import rollout

        out = np.empty((1, n, s0.size))
        sens = np.empty((1, n, m.nsensordata))
        per = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            rollout.rollout(m, d, s0[None, :], nstep=n, state=out, sensordata=sens)
            per.append((time.perf_counter() - t0) / n)
        timer = "mujoco.rollout"
    except ImportError:
        per = []
        for _ in range(repeats):
            mujoco.mj_setState(m, d, s0, spec)
            t0 = time.perf_counter()
            for _ in range(n):
                mujoco.mj_step(m, d)
            per.append((time.perf_counter() - t0) / n)
        timer = "python loop"
    return dict(wall_per_step_s=statistics.median(per), repeats=repeats, timer=timer)


def bar_periods():
    i_pivot = 1.0 * (BAR_EDGES[2] ** 2 + BAR_EDGES[0] ** 2) / 12.0 + 1.0 * 0.5**2
    w = math.sqrt(1.0 * G * 0.5 / i_pivot)
    small = 2 * math.pi / w
    try:
        from scipy.special import ellipk

        large = 4.0 / w * float(ellipk(math.sin(BAR_THETA0 / 2) ** 2))
    except ImportError:
        large = None
    return dict(I_pivot=i_pivot, small_amplitude=small, amplitude_0_5=large)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    ap.add_argument("--dts", nargs="+", type=float, default=[1e-3, 1e-4])
    ap.add_argument("--integrators", nargs="+", default=["Euler", "RK4", "implicitfast"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-timing", action="store_true", help="skip the timed runs")
    ap.add_argument("--json", help="write the results here (a new file)")
    a = ap.parse_args(argv)
    print(f"MuJoCo {mujoco.__version__}")
    report = dict(mujoco=mujoco.__version__, inertia=check_inertia(), bar_period=bar_periods(), runs=[])
    describe_start()
    bp = report["bar_period"]
    print(f"hinged bar period: small-amplitude {bp['small_amplitude']:.6f} s, at 0.5 rad {bp['amplitude_0_5']} s")
    print(f"{'model':17s} {'integrator':12s} {'dt':>7s} {'max|E-E0| J':>12s} {'E_end-E0 J':>12s} "
          f"{'period s':>9s} {'us/step':>8s}")
    for name in a.models:
        for dt in a.dts:
            for integ in a.integrators:
                r = dict(model=name, integrator=integ, dt=dt, **energy_run(name, dt, integ))
                if not a.no_timing:
                    r.update(timed_runs(name, dt, integ, a.repeats))
                report["runs"].append(r)
                per = f"{r['period']:.5f}" if r.get("period") else "-"
                us = f"{1e6 * r['wall_per_step_s']:.2f}" if "wall_per_step_s" in r else "-"
                print(f"{name:17s} {integ:12s} {dt:7.0e} {r['max_abs_drift']:12.3e} {r['end_drift']:12.3e} "
                      f"{per:>9s} {us:>8s}", flush=True)
    if a.json:
        with open(a.json, "x") as f:
            json.dump(report, f, indent=1)
        print(f"wrote {a.json}")
    return report


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
