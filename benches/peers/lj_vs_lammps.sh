#!/usr/bin/env bash
# LAMMPS's bench/in.lj against `stiffbench bench lj`, in one run, alternating (serial: one process,
# one thread each).
#
#   bash benches/peers/lj_vs_lammps.sh [CELLS] [REPEATS]      (defaults: 20 and 3)
#
# Prints the CSV rows of benches/peers/lammps_lj.sh and of `stiffbench bench lj`, each with the
# code in front (lammps / stiffbench): compare step_ms (wall) on a calm machine, cpu_step_ms (the
# loop's processor time) on a shared one. Builds stiffbench in release first.
set -euo pipefail
CELLS=${1:-20}
REPEATS=${2:-3}
cd "$(dirname "$0")/../.."
cargo build --release --quiet
BIN=target/release/stiffbench
echo "code,seed,atoms,epair0,temp100,etotal0,etotal100,max_abs_drift,loop_s,step_ms,cpu_step_ms,builds"
for _ in $(seq "$REPEATS"); do
  bash benches/peers/lammps_lj.sh "$CELLS" 87287 | tail -n +2 | sed 's/^/lammps,/'
  RAYON_NUM_THREADS=1 "$BIN" bench lj --cells "$CELLS" --steps 100 --seeds 87287 | tail -n +2 | sed 's/^/stiffbench,/'
done
