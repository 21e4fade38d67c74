#!/usr/bin/env bash
# Before a build: fails at once, and says why, when the disk that holds cargo's
# target directory has too little room for the whole test suite. A full run
# (`scripts/test.sh`: the debug build of every target, the browser and client
# toolchains) leaves about 5 GB, and a linker that runs out of space half-way fails
# with "No space left on device" minutes in, naming an archive, not the cause.
#
# Usage: bash scripts/preflight.sh   (GAITPLAN_MIN_FREE_GB sets the floor, default 6)
set -euo pipefail
cd "$(dirname "$0")/.."
need_gb=${GAITPLAN_MIN_FREE_GB:-6}
target=${CARGO_TARGET_DIR:-$(pwd)/target}
# The nearest directory that exists on the way to the target (it may not exist yet).
dir=$target
while [ ! -d "$dir" ]; do dir=$(dirname "$dir"); done
free_kb=$(df -Pk "$dir" | awk 'NR == 2 {print $4}')
free_gb=$(awk -v k="$free_kb" 'BEGIN {printf "%.1f", k / 1048576}')
if awk -v k="$free_kb" -v g="$need_gb" 'BEGIN {exit !(k < g * 1048576)}'; then
  echo "preflight: $free_gb GB free on the disk of $target, and the test suite needs about $need_gb GB; free some space (old target directories, say) or set CARGO_TARGET_DIR to a larger disk" >&2
  exit 1
fi
echo "preflight: $free_gb GB free on the disk of $target"
