#!/usr/bin/env bash
# The project's one test command (README "Tests"; .ci/run calls exactly this).
# Builds the Rust extension from source and installs the package with its test extra, then runs
# the Rust checks (no_std build, fmt, clippy, cargo test), ruff, mypy and stubtest, and pytest.
# Fails on any part.
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet -e ".[test]"
cargo build --quiet -p refgov-core --no-default-features
cargo fmt --all --check
cargo clippy --quiet --workspace --all-targets -- -D warnings
# Every Rust test (unit, integration, the no-allocation proofs, the C ABI's status tests) in one
# optimized build with debug assertions and overflow checks on (profile `ci` in Cargo.toml): the
# no-allocation proofs see optimized code, and one build replaces a debug build plus three
# release builds of the test binaries.
cargo test --quiet --workspace --profile ci
# C ABI: the release static library and the C test (header as C90/C99, golden vectors of both
# governors bit for bit, every status, the --emit-c export opened heap-free, all under
# valgrind). The header check is crates/refgov-capi/tests/header.rs.
bash tests/c/run.sh
# Link-time proof that the C ABI's per-sample entry points cannot panic (docs/capi.md
# "Panics"; every governor, the command governor included): the release build of an example
# calling each of them links only if no panic path is left (it then checks their statuses).
# Reuses the release build of run.sh: about 1 min.
cargo run --quiet --release -p refgov-capi --features no-panic --example no_panic
# Fuzz smoke (docs/fuzz.md): the cargo-fuzz bodies on stable, no cargo-fuzz, no nightly: every
# committed corpus file plus a few thousand inputs from a fixed seed (about 3 s once built); the
# C entry points' smoke is its capi and capi_open targets (docs/capi.md, "Fuzzing").
cargo fmt --manifest-path fuzz/Cargo.toml --check
# The workspace's target directory is shared (the same crates are reused, not rebuilt).
CARGO_TARGET_DIR="$PWD/target" cargo clippy --quiet --manifest-path fuzz/Cargo.toml \
    --no-default-features --all-targets -- -D warnings
CARGO_TARGET_DIR="$PWD/target" cargo test --quiet --manifest-path fuzz/Cargo.toml \
    --no-default-features
# The own solver checked against a library (docs/beyond.md, "The solver against the
# libraries"): DAQP (vendored C, built with cc) at the governed impulse response's hardest
# samples, and the slack form the libraries take. Its own workspace; clarabel (about 2 CPU
# minutes to build) and OSQP (cmake) are only built by the benchmark and `cargo test --release`
# there. About 90 s of CPU to build from scratch (nalgebra, serde_json, the core, DAQP's C) and
# 14 s to run in debug; the workspace's target directory is shared so the same crates are reused.
cargo fmt --manifest-path benches/qp-compare/Cargo.toml --check
CARGO_TARGET_DIR="$PWD/target" cargo clippy --quiet --manifest-path benches/qp-compare/Cargo.toml \
    --no-default-features --features daqp --all-targets -- -D warnings
CARGO_TARGET_DIR="$PWD/target" cargo test --quiet --manifest-path benches/qp-compare/Cargo.toml \
    --no-default-features --features daqp
# The standalone runner binary (tests/test_rt_runner.py runs it against refgov rt).
cargo build --quiet --release -p refgov-rt --bin refgov-rt
python3 -m ruff check python tests benches scripts
python3 -m ruff format --check python tests benches scripts
# Types: mypy --strict on python/refgov ([tool.mypy] in pyproject.toml), and the stub
# python/refgov/_core.pyi against the compiled module (1.5-2 min together, cold, on 2 cores).
python3 -m mypy
python3 -m mypy.stubtest refgov._core
if ! command -v halrun > /dev/null; then
    echo "test.sh: LinuxCNC (halrun) is not installed: SKIPPING the LinuxCNC tests" \
        "(tests/test_linuxcnc*.py: pid identification in halrun, examples/linuxcnc/run.sh)"
fi
# Two workers (the CI machine has two cores); the LinuxCNC tests share one worker
# (xdist_group "linuxcnc": one HAL session at a time).
python3 -m pytest -n 2 --dist loadgroup
# The abi3 wheel, installed into a fresh venv outside the tree, imports and runs (~8 min here).
bash scripts/wheel_smoke.sh
