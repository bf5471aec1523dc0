#!/usr/bin/env bash
# The project's one test command (README "Tests"; .ci/run calls exactly this).
# Builds the Rust extension from source and installs the package with its test extra, then runs
# the Rust checks (no_std build, fmt, clippy, cargo test), the C ABI test, the no-panic proof,
# the fuzz smoke, the solver-against-DAQP check, ruff, mypy and stubtest, pytest and the wheel
# smoke. Fails on any part.
#
# Two cores: a step that leaves one idle (a serial chain of crates, a link, a single-threaded
# tool) has another beside it in the background. Background steps print their output when
# collected (`collect`, before pytest) and fail the suite there. Each profile has its own target
# directory lock, so the debug/ci cargo steps never wait for the release ones.
set -euo pipefail
cd "$(dirname "$0")/.."

bg_pids=()
bg_logs=()
bg_names=()
bg_dir="$(mktemp -d)"
trap 'kill "${bg_pids[@]}" 2> /dev/null || true; rm -rf "$bg_dir"' EXIT
background() {
    local name=$1
    shift
    bg_names+=("$name")
    bg_logs+=("$bg_dir/${#bg_names[@]}.log")
    "$@" > "${bg_logs[-1]}" 2>&1 &
    bg_pids+=($!)
}
collect() {
    local i
    for i in "${!bg_pids[@]}"; do
        if wait "${bg_pids[$i]}"; then
            cat "${bg_logs[$i]}"
        else
            cat "${bg_logs[$i]}"
            echo "test.sh: FAILED: ${bg_names[$i]}" >&2
            exit 1
        fi
    done
    bg_pids=()
}

cargo fmt --all --check
# Beside the editable install's release build (mostly a serial chain: nalgebra, the core, the
# runner, the binding, one LTO link): the no_std build, and clippy in the `ci` profile (its lints
# are the dev profile's, debug assertions on; its build scripts and proc macros are then the
# ones `cargo test --profile ci` uses).
background "no_std build, clippy" bash -c "cargo build --quiet -p refgov-core --no-default-features \
    && cargo clippy --quiet --workspace --all-targets --profile ci -- -D warnings"
python3 -m pip install --quiet -e ".[test]"
# Types: mypy --strict on python/refgov ([tool.mypy] in pyproject.toml), and the stub
# python/refgov/_core.pyi against the compiled module (single-threaded, 1-2 min).
background "mypy, stubtest" bash -c "python3 -m mypy && python3 -m mypy.stubtest refgov._core"
# The standalone runner binary (tests/test_rt_runner.py runs it against refgov rt): its
# dependencies are the editable install's release builds (both are LTO artifacts only), so this
# is the runner's own crate and link. Then the abi3 wheel, installed into a fresh venv outside
# the tree, imports and runs (its release build is the editable install's; the rest is pip).
# Not built together with the C library: the library's rlib makes cargo build its dependencies
# in another LTO mode, which would rebuild the runner's too.
background "runner build, wheel smoke" bash -c "cargo build --quiet --release -p refgov-rt \
    --bin refgov-rt && bash scripts/wheel_smoke.sh"
# Every Rust test (unit, integration, the no-allocation proofs, the C ABI's status tests) in one
# optimized build with debug assertions and overflow checks on (profile `ci` in Cargo.toml): the
# no-allocation proofs see optimized code, and one build replaces a debug build plus three
# release builds of the test binaries. refgov-py has no Rust tests (tested from Python) and is
# left out so that its pyo3/numpy do not change num-traits' features: the core, the C ABI and
# nalgebra are then the same builds fuzz/ and qp-compare need below.
cargo test --quiet --workspace --exclude refgov-py --profile ci
# C ABI: the release static library and the C test (header as C90/C99, golden vectors of both
# governors bit for bit, every status, the --emit-c export opened heap-free, all under
# valgrind). The header check is crates/refgov-capi/tests/header.rs.
bash tests/c/run.sh
# Link-time proof that the C ABI's per-sample entry points cannot panic (docs/capi.md
# "Panics"; every governor, the command governor included): the release build of an example
# calling each of them links only if no panic path is left (it then checks their statuses).
cargo run --quiet --release -p refgov-capi --features no-panic --example no_panic
# Fuzz smoke (docs/fuzz.md): the cargo-fuzz bodies on stable, no cargo-fuzz, no nightly: every
# committed corpus file plus a few thousand inputs from a fixed seed (about 3 s once built); the
# C entry points' smoke is its capi and capi_open targets (docs/capi.md, "Fuzzing").
cargo fmt --manifest-path fuzz/Cargo.toml --check
# The workspace's target directory and profile `ci` (the same in fuzz/Cargo.toml) are shared:
# the core, the C ABI and their dependencies are reused from the steps above, not rebuilt.
CARGO_TARGET_DIR="$PWD/target" cargo clippy --quiet --manifest-path fuzz/Cargo.toml \
    --no-default-features --all-targets --profile ci -- -D warnings
CARGO_TARGET_DIR="$PWD/target" cargo test --quiet --manifest-path fuzz/Cargo.toml \
    --no-default-features --profile ci
# The own solver checked against a library (docs/beyond.md, "The solver against the
# libraries"): DAQP (vendored C, built with cc) at the governed impulse response's hardest
# samples, and the slack form the libraries take. Its own workspace; clarabel (about 2 CPU
# minutes to build) and OSQP (cmake) are only built by the benchmark and `cargo test --release`
# there. The workspace's target directory and profile `ci` (the same in its Cargo.toml) are
# shared, so nalgebra, serde_json, the core and the runner are reused; DAQP's C and the package
# itself are built here.
cargo fmt --manifest-path benches/qp-compare/Cargo.toml --check
CARGO_TARGET_DIR="$PWD/target" cargo clippy --quiet --manifest-path benches/qp-compare/Cargo.toml \
    --no-default-features --features daqp --all-targets --profile ci -- -D warnings
CARGO_TARGET_DIR="$PWD/target" cargo test --quiet --manifest-path benches/qp-compare/Cargo.toml \
    --no-default-features --features daqp --profile ci
python3 -m ruff check python tests benches scripts
python3 -m ruff format --check python tests benches scripts
collect
if ! command -v halrun > /dev/null; then
    echo "test.sh: LinuxCNC (halrun) is not installed: SKIPPING the LinuxCNC tests" \
        "(tests/test_linuxcnc*.py: pid identification in halrun, examples/linuxcnc/run.sh)"
fi
# Two workers (the CI machine has two cores); the LinuxCNC tests share one worker
# (xdist_group "linuxcnc": one HAL session at a time).
python3 -m pytest -n 2 --dist loadgroup
