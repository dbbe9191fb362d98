#!/usr/bin/env python3
"""P2 stiff chain: stiffbench's adaptive integrators beside scipy's solve_ivp (BDF, Radau, LSODA)
and diffsol (BDF, TR-BDF2, ESDIRK34), all in the same run, at rtol = atol in {1e-3, 1e-6, 1e-9}
(the tolerances both peers run), each timed --runs times (median, min, max), the largest
position error at t = 1 s against results/stiff_chain_reference.txt.

Writes into --out (default docs/results/p2): p2.csv (one row per solver and tolerance), p2.svg
(the work-precision diagram: max position error against median wall time, log-log),
p2-compare.toml (stiffbench's experiment) and stiffbench/ (its results.csv and report.md).

Usage, from the repository's root (after `bash benches/peers/setup.sh` and building the diffsol
peer as benches/peers/README.md says):
  .peer-venv/bin/python benches/peers/p2_compare.py [--runs 5] [--out docs/results/p2]
      [--methods bdf,tr-bdf2,esdirk34,radau5,rk45] [--diffsol target/diffsol_peer/release/diffsol_peer]
      [--no-scipy] [--no-diffsol]
Methods stiffbench does not list are left out (and said so). Nothing here is a timed test:
absolute times depend on the machine and its load; compare within one run.
"""
import argparse
import csv
import math
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
REF = os.path.join(HERE, "results", "stiff_chain_reference.txt")
SCENE = os.path.join(REPO, "experiments", "scenes", "p2-chain.toml")
TOLS = [1e-3, 1e-6, 1e-9]
FIELDS = ["source", "method", "rtol", "atol", "wall_ms", "wall_ms_min", "wall_ms_max", "runs",
          "nfe", "nje", "nsetups", "nni", "netf", "steps", "max_pos_err", "us_per_nfe"]


def listed_integrators(exe):
    out = subprocess.run([exe, "list"], check=True, capture_output=True, text=True).stdout
    names = []
    for line in out.splitlines()[2:]:
        if not line.startswith("  "):
            break
        names.append(line.split()[0])
    return names


def stiffbench_rows(exe, methods, runs, out):
    """One experiment: every method once per tolerance, timed `runs` times one at a time."""
    # the experiment file is kept beside the results (paths relative to it, so that the results
    # name no machine's folders)
    exp = os.path.join(out, "p2-compare.toml")
    rel = lambda p: os.path.relpath(p, out)
    tol = ", ".join(f"{t:g}" for t in TOLS)
    with open(exp, "w") as fh:
        fh.write("# written by benches/peers/p2_compare.py: stiffbench's part of the P2 comparison\n")
        fh.write(f'name = "p2-compare"\nscene = "{rel(SCENE)}"\n')
        fh.write("integrators = [%s]\n" % ", ".join(f'"{m}"' for m in methods))
        fh.write(f"dt = [0.01]\nt_end = 1.0\nrtol = [{tol}]\natol = [{tol}]\nrepeats = {runs}\n")
        fh.write(f'[reference]\nfile = "{rel(REF)}"\n')
    sb_out = os.path.join(out, "stiffbench")
    subprocess.run([exe, "experiment", os.path.relpath(exp, REPO), "--out", os.path.relpath(sb_out, REPO),
                    "--jobs", "1", "--force"], check=True, cwd=REPO)
    rows = []
    with open(os.path.join(sb_out, "results.csv")) as fh:
        for r in csv.DictReader(fh):
            if r["status"] != "completed":
                print(f"stiffbench {r['integrator']} rtol {r['rtol']}: {r['reason']}", file=sys.stderr)
                continue
            nfe = int(r["nfe"])
            wall = float(r["wall_s"]) * 1e3
            rows.append(dict(source="stiffbench", method=r["integrator"], rtol=float(r["rtol"]),
                             atol=float(r["atol"]), wall_ms=wall,
                             wall_ms_min=float(r["wall_s_min"]) * 1e3,
                             wall_ms_max=float(r["wall_s_max"]) * 1e3, runs=int(r["repeats"]),
                             nfe=nfe, nje=int(r["nje"]), nsetups=int(r["nsetups"]),
                             nni=int(r["nni"]), netf=int(r["netf"]), steps=int(r["nst"]),
                             max_pos_err=float(r["error_max"]), us_per_nfe=1e3 * wall / max(nfe, 1)))
    return rows


def scipy_rows(python, runs):
    cmd = [python, os.path.join(HERE, "stiff_chain.py"), "bench", "--runs", str(runs),
           "--jac", "analytic", "--ref", REF]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    rows = []
    for line in out.splitlines()[1:]:
        f = line.split()
        if len(f) != 11:
            continue
        method, _, rtol, wall, nfev, _, njev, nlu, steps, _, perr = f
        w = float(wall)
        rows.append(dict(source="scipy", method=method, rtol=float(rtol), atol=float(rtol),
                         wall_ms=w, wall_ms_min="", wall_ms_max="", runs=runs, nfe=int(nfev),
                         nje=int(njev), nsetups=int(nlu), nni="", netf="", steps=int(steps),
                         max_pos_err=float(perr), us_per_nfe=1e3 * w / max(int(nfev), 1)))
    return rows


def diffsol_rows(exe, runs):
    out = subprocess.run([exe, "--runs", str(runs), "--ref", REF], check=True,
                         capture_output=True, text=True).stdout
    rows = []
    for line in out.splitlines()[1:]:
        f = line.split()
        if len(f) != 12:
            continue
        backend, method, rtol, wall, nrhs, njv, steps, lu, newton, efail, _, perr = f
        w = float(wall)
        rows.append(dict(source="diffsol-" + backend, method=method, rtol=float(rtol),
                         atol=float(rtol), wall_ms=w, wall_ms_min="", wall_ms_max="", runs=runs,
                         nfe=int(nrhs), nje=int(njv), nsetups=int(lu), nni=int(newton),
                         netf=int(efail), steps=int(steps), max_pos_err=float(perr),
                         us_per_nfe=1e3 * w / max(int(nrhs), 1)))
    return rows


def svg(rows, path):
    """Log-log work-precision: max position error against median wall time, one line per solver."""
    pts = [r for r in rows if r["max_pos_err"] > 0 and r["wall_ms"] > 0]
    if not pts:
        return
    W, H, L, B, T, R = 900, 600, 80, 60, 40, 260
    xs = [math.log10(r["wall_ms"]) for r in pts]
    ys = [math.log10(r["max_pos_err"]) for r in pts]
    x0, x1 = math.floor(min(xs)), math.ceil(max(xs))
    y0, y1 = math.floor(min(ys)), math.ceil(max(ys))
    x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    px = lambda x: L + (x - x0) / (x1 - x0) * (W - L - R)
    py = lambda y: H - B - (y - y0) / (y1 - y0) * (H - B - T)
    colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
              "#7f7f7f", "#bcbd22", "#17becf", "#000000", "#aa3377", "#44aa99", "#999933"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
           f'<rect width="{W}" height="{H}" fill="white"/>',
           f'<text x="{W / 2 - 130}" y="20" font-size="15">P2: max position error at t = 1 s against wall time</text>']
    for e in range(x0, x1 + 1):
        out.append(f'<line x1="{px(e)}" y1="{T}" x2="{px(e)}" y2="{H - B}" stroke="#ddd"/>')
        out.append(f'<text x="{px(e) - 12}" y="{H - B + 16}">1e{e}</text>')
    for e in range(y0, y1 + 1):
        out.append(f'<line x1="{L}" y1="{py(e)}" x2="{W - R}" y2="{py(e)}" stroke="#ddd"/>')
        out.append(f'<text x="{L - 40}" y="{py(e) + 4}">1e{e}</text>')
    out.append(f'<text x="{(W - R) / 2}" y="{H - 15}">median wall time (ms)</text>')
    out.append(f'<text x="15" y="{H / 2 + 60}" transform="rotate(-90 15 {H / 2 + 60})">max |x - x_ref| (m)</text>')
    keys = []
    for r in pts:
        k = (r["source"], r["method"])
        if k not in keys:
            keys.append(k)
    for i, k in enumerate(keys):
        c = colors[i % len(colors)]
        line = sorted([r for r in pts if (r["source"], r["method"]) == k], key=lambda r: -r["rtol"])
        d = " ".join(f"{px(math.log10(r['wall_ms'])):.1f},{py(math.log10(r['max_pos_err'])):.1f}" for r in line)
        dash = "" if k[0] == "stiffbench" else ' stroke-dasharray="5,3"'
        out.append(f'<polyline points="{d}" fill="none" stroke="{c}" stroke-width="2"{dash}/>')
        for r in line:
            out.append(f'<circle cx="{px(math.log10(r["wall_ms"])):.1f}" cy="{py(math.log10(r["max_pos_err"])):.1f}" r="3" fill="{c}"/>')
        yl = T + 10 + 16 * i
        out.append(f'<line x1="{W - R + 15}" y1="{yl}" x2="{W - R + 40}" y2="{yl}" stroke="{c}" stroke-width="2"{dash}/>')
        out.append(f'<text x="{W - R + 45}" y="{yl + 4}">{k[0]} {k[1]}</text>')
    out.append("</svg>")
    with open(path, "w") as fh:
        fh.write("\n".join(out) + "\n")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--out", default=os.path.join(REPO, "docs", "results", "p2"))
    p.add_argument("--methods", default="bdf,tr-bdf2,esdirk34,radau5,rk45")
    p.add_argument("--stiffbench", default=os.path.join(REPO, "target", "release", "stiffbench"))
    p.add_argument("--diffsol", default=os.path.join(REPO, "target", "diffsol_peer", "release", "diffsol_peer"))
    p.add_argument("--no-scipy", action="store_true")
    p.add_argument("--no-diffsol", action="store_true")
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    listed = listed_integrators(a.stiffbench)
    methods = [m for m in a.methods.split(",") if m in listed]
    missing = [m for m in a.methods.split(",") if m not in listed]
    if missing:
        print("not in this stiffbench (left out): " + ", ".join(missing), file=sys.stderr)
    rows = stiffbench_rows(a.stiffbench, methods, a.runs, a.out)
    if not a.no_scipy:
        rows += scipy_rows(sys.executable, a.runs)
    if not a.no_diffsol:
        if os.path.exists(a.diffsol):
            rows += diffsol_rows(a.diffsol, a.runs)
        else:
            print(f"no diffsol peer at {a.diffsol} (build it as benches/peers/README.md says)", file=sys.stderr)
    with open(os.path.join(a.out, "p2.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    svg(rows, os.path.join(a.out, "p2.svg"))
    print(f"{'source':16s} {'method':16s} {'rtol':>6s} {'wall ms':>9s} {'nfe':>7s} {'us/nfe':>7s} {'max|dpos|':>10s}")
    for r in rows:
        print(f"{r['source']:16s} {r['method']:16s} {r['rtol']:6.0e} {r['wall_ms']:9.2f} {r['nfe']:7d} "
              f"{r['us_per_nfe']:7.3f} {r['max_pos_err']:10.3e}")
    print("wrote", os.path.join(a.out, "p2.csv"), "and p2.svg")


if __name__ == "__main__":
    main()
