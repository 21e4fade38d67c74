#!/usr/bin/env bash
# The whole test suite, on a fresh machine: installs what the tests need, then runs
# every test (Rust unit and integration tests, on SQLite and again on a throwaway
# PostgreSQL cluster; browser tests of the web viewer; the API fuzzer). Fails loudly
# when something cannot be installed or a test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
log_dir="$root/target/test-logs"
mkdir -p "$log_dir"

step() { printf '\n==> %s\n' "$*"; }

bash scripts/preflight.sh

step "cargo test (unit and integration tests, debug build, SQLite)"
cargo test --all-targets 2>&1 | tee "$log_dir/cargo-test.log"

# The same in-process API tests on PostgreSQL (each test on a fresh database of a
# throwaway cluster), plus the tests of several instances on one database, which a
# plain `cargo test` reports as ignored. The tests that start the binary on a
# SQLite file (crash, load, hardening, restart, CLI, Dockerfile) ran above.
step "cargo test on PostgreSQL (the API tests and several instances on one database)"
# shellcheck source=scripts/postgres.sh
source scripts/postgres.sh
start_test_postgres
cargo test --test api -- --include-ignored \
  --skip crash:: --skip load:: --skip hardening:: --skip served:: --skip restart:: \
  --skip cli:: --skip dockerfile:: 2>&1 | tee "$log_dir/cargo-test-postgres.log"
stop_test_postgres

if [ -x tests/browser/run.sh ]; then
  step "browser tests of the web viewer"
  GAITPLAN_BIN="${CARGO_TARGET_DIR:-$root/target}/debug/gaitplan" bash tests/browser/run.sh 2>&1 | tee "$log_dir/browser.log"
fi

if [ -x tests/client/run.sh ]; then
  step "generated Python client and ROS 2 round trips (openapi-python-client, rosbags)"
  GAITPLAN_BIN="${CARGO_TARGET_DIR:-$root/target}/debug/gaitplan" bash tests/client/run.sh 2>&1 | tee "$log_dir/client.log"
fi

if [ -x tests/fuzz/run.sh ]; then
  step "schemathesis fuzzing of the served OpenAPI spec"
  GAITPLAN_BIN="${CARGO_TARGET_DIR:-$root/target}/debug/gaitplan" bash tests/fuzz/run.sh 2>&1 | tee "$log_dir/fuzz.log"
fi

# One closing line over every runner: cargo's "test result" lines and node's "# pass/# fail".
passed=0; failed=0
while read -r p f; do passed=$((passed + p)); failed=$((failed + f)); done < <(
  grep -hE '^test result: ' "$log_dir"/cargo-test.log "$log_dir"/cargo-test-postgres.log | sed -E 's/.* ([0-9]+) passed; ([0-9]+) failed.*/\1 \2/'
)
if [ -f "$log_dir/browser.log" ]; then
  bp=$(grep -hE '^# pass ' "$log_dir/browser.log" | awk '{s+=$3} END {print s+0}')
  bf=$(grep -hE '^# fail ' "$log_dir/browser.log" | awk '{s+=$3} END {print s+0}')
  passed=$((passed + bp)); failed=$((failed + bf))
fi
if [ -f "$log_dir/client.log" ]; then
  read -r cp cf < <(sed -nE 's/^client: ([0-9]+) passed, ([0-9]+) failed$/\1 \2/p' "$log_dir/client.log" | tail -1)
  passed=$((passed + ${cp:-0})); failed=$((failed + ${cf:-1}))
fi
echo
echo "all suites: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
