#!/usr/bin/env bash
# One-time setup of the peers (Debian, root): CHOLMOD with OpenBLAS, and a virtualenv with
# requirements.txt (numpy, scipy, scikit-sparse for the cloth peer; mujoco for the rigid-body peer).
# Usage, from the repository's root: bash benches/peers/setup.sh [VENV_DIR]
#   (default: a folder .peer-venv in the current directory, which .gitignore leaves out)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=${1:-.peer-venv}
if ! dpkg -s libsuitesparse-dev >/dev/null 2>&1 || ! dpkg -s libopenblas0-pthread >/dev/null 2>&1; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q libsuitesparse-dev libopenblas0-pthread
fi
[ -d "$venv" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
"$venv/bin/pip" install -q -r "$here/requirements.txt"
echo "peer ready: $venv/bin/python $here/cloth.py bench --n 64 --solvers cholmod --steps 20 --runs 3"
echo "            $venv/bin/python $here/rigid_vs_mujoco.py   (MuJoCo beside stiffbench, rigid bodies)"
