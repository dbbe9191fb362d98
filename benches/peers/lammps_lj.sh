#!/usr/bin/env bash
# The LAMMPS LJ benchmark (LAMMPS's bench/in.lj) as the peer of `stiffbench bench lj`.
#
#   bash benches/peers/lammps_lj.sh [CELLS] [SEED...]      (defaults: 20 and 87287)
#
# Writes in.lj (bench/in.lj with the cell count, the seed and `thermo 10`) into a scratch folder,
# runs `lmp` (Debian: `apt-get install -y lammps`) on one process and one thread, and prints one
# CSV row per seed:
#   seed,atoms,epair0,temp100,etotal0,etotal100,max_abs_drift,loop_s,step_ms,cpu_step_ms,builds
# (per-atom LJ units; max_abs_drift is max |E(t) - E(0)| per atom over the thermo rows every 10
# steps; step_ms is LAMMPS's "Loop time" over 100 steps, cpu_step_ms the same times its "% CPU
# use" (the loop's processor time, what a shared machine leaves comparable); builds its
# "Neighbor list builds"). The same columns as `stiffbench bench lj` prints.
set -euo pipefail
CELLS=${1:-20}
shift || true
SEEDS=("$@")
[ ${#SEEDS[@]} -eq 0 ] && SEEDS=(87287)
LMP=${LMP:-lmp}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
echo "seed,atoms,epair0,temp100,etotal0,etotal100,max_abs_drift,loop_s,step_ms,cpu_step_ms,builds"
for SEED in "${SEEDS[@]}"; do
  cat > "$WORK/in.lj" <<IN
# 3d Lennard-Jones melt (LAMMPS bench/in.lj; thermo every 10 steps)
units		lj
atom_style	atomic
lattice		fcc 0.8442
region		box block 0 $CELLS 0 $CELLS 0 $CELLS
create_box	1 box
create_atoms	1 box
mass		1 1.0
velocity	all create 1.44 $SEED loop geom
pair_style	lj/cut 2.5
pair_coeff	1 1 1.0 1.0 2.5
neighbor	0.3 bin
neigh_modify	delay 0 every 20 check no
fix		1 all nve
thermo		10
run		100
IN
  (cd "$WORK" && OMP_NUM_THREADS=1 "$LMP" -in in.lj -log log.lammps -screen none)
  python3 - "$WORK/log.lammps" "$SEED" <<'PY'
import sys, re
log, seed = sys.argv[1], sys.argv[2]
lines = open(log).read().splitlines()
rows, atoms, loop, cpu, builds = [], None, None, 100.0, ""
i = 0
while i < len(lines):
    l = lines[i]
    if l.split()[:1] == ["Step"]:
        head = l.split()
        i += 1
        while i < len(lines) and re.match(r"^\s*\d", lines[i]):
            rows.append(dict(zip(head, map(float, lines[i].split()))))
            i += 1
        continue
    m = re.match(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps with (\d+) atoms", l)
    if m:
        loop, steps, atoms = float(m.group(1)), int(m.group(2)), int(m.group(3))
    m = re.match(r"\s*([0-9.]+)% CPU use", l)
    if m:
        cpu = float(m.group(1))
    m = re.match(r"Neighbor list builds = (\d+)", l)
    if m:
        builds = m.group(1)
    i += 1
e0 = rows[0]["TotEng"]
drift = max(abs(r["TotEng"] - e0) for r in rows)
print(f"{seed},{atoms},{rows[0]['E_pair']:.7f},{rows[-1]['Temp']:.6f},{e0:.7f},{rows[-1]['TotEng']:.7f},{drift:.3e},{loop:.4f},{1e3*loop/steps:.3f},{1e3*loop*cpu/100/steps:.3f},{builds}")
PY
done
