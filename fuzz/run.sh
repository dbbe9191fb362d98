#!/usr/bin/env bash
# Runs one fuzz target (scene or experiment) with the project's limits, after seeding its corpus
# from the shipped experiments and scenes. Usage, from the repository root:
#   fuzz/run.sh scene [-runs=N | -max_total_time=S] [more libFuzzer flags]
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`). See docs/fuzzing.md.
set -euo pipefail
target="${1:?usage: fuzz/run.sh scene|experiment [libFuzzer flags]}"
shift
cd "$(dirname "$0")/.."
corpus="fuzz/corpus/$target"
mkdir -p "$corpus" "fuzz/artifacts/$target"
case "$target" in
  scene) cp -n experiments/scenes/*.toml fuzz/seeds/scene/*.toml "$corpus"/ ;;
  experiment) cp -n experiments/*.toml fuzz/seeds/experiment/*.toml "$corpus"/ ;;
  *) echo "unknown target $target (scene or experiment)" >&2; exit 2 ;;
esac
exec cargo +nightly fuzz run -O -s none "$target" "$corpus" -- \
  -dict=fuzz/scene.dict -rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 \
  -print_final_stats=1 "$@"
