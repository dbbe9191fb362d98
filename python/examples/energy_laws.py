"""Energy laws on the harmonic oscillator, from Python: the figure of docs/results/energy-laws
(total energy against time at dt = 0.1 s for the eight fixed-step integrators).

    python energy_laws.py [--out energy_laws.png] [--quick]

Prints, for each integrator, E(t_end) / E(0) and the closed-form law where one exists:
explicit Euler gains (1 + h^2) per step, implicit Euler loses 1 / (1 + h^2) per step, the
symplectic methods keep a modified energy (bounded oscillation), the midpoint rule keeps E.
"""
import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import stiffbench  # noqa: E402

SCENE = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "scenes" / "oscillator.toml"
INTEGRATORS = ["explicit-euler", "symplectic-euler", "velocity-verlet", "rk4", "implicit-euler",
               "implicit-euler-linearized", "implicit-midpoint", "bdf2"]
# the closed-form energy ratio after n steps of h on x'' = -x, where there is one
LAWS = {"explicit-euler": lambda h, n: (1 + h * h) ** n,
        "implicit-euler": lambda h, n: (1 + h * h) ** -n,
        "implicit-midpoint": lambda h, n: 1.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="energy_laws.png")
    ap.add_argument("--quick", action="store_true", help="t_end = 10 s instead of 20 s")
    args = ap.parse_args()
    dt, t_end = 0.1, (10.0 if args.quick else 20.0)
    fig, ax = plt.subplots(figsize=(9, 5))
    print("# integrator  E(t_end)/E(0)  closed-form law")
    for name in INTEGRATORS:
        r = stiffbench.run(str(SCENE), integrator=name, dt=dt, t_end=t_end)
        e = r.energy["total"]
        ratio = e[-1] / e[0]
        law = LAWS.get(name)
        print(f"{name} {ratio:.12g} {law(dt, r.summary['steps']) if law else '-'}")
        ax.plot(r.t, e, label=name, lw=1.5)
    ax.set_ylim(0.0, 1.55)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("total energy E (J)")
    ax.set_title(f"Total energy against time (dt = {dt} s), harmonic oscillator")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)


if __name__ == "__main__":
    main()
