#!/usr/bin/env bash
# The C test of the C ABI (called by scripts/test.sh; needs the package installed for
# `refgov design`, gcc and valgrind):
# 1. the header alone compiles as C90 and C99 (-pedantic -Wall -Wextra -Werror) and as C++;
# 2. bundles, golden vectors and the --emit-c export of both governors from `refgov design`
#    (the command golden must hold certified decisions, guarantee all_future), and one broken
#    bundle per bundle status (the bad_bundles example);
# 3. tests/c/test_capi.c against target/release/librefgov_capi.a, run under valgrind
#    (memory errors or leaks fail); tests/c/test_open_in.c for each design under valgrind,
#    whose heap summary must show 0 allocations (refgov_open_in allocates nothing).
set -euo pipefail
cd "$(dirname "$0")/../.."

CC=${CC:-cc}
CFLAGS=(-std=c99 -pedantic -Wall -Wextra -Werror -O2 -g)
INC=(-Icrates/refgov-capi/include)
LIB=target/release/librefgov_capi.a
# What rustc says a std staticlib needs (cargo rustc -- --print native-static-libs).
LIBS=(-lgcc_s -lutil -lrt -lpthread -lm -ldl -lc)
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT

cargo build --quiet --release -p refgov-capi --lib --example bad_bundles
test -f "$LIB"

printf '#include "refgov.h"\nint main(void) { return refgov_abi_version() == REFGOV_ABI_VERSION ? 0 : 1; }\n' \
    > "$OUT/header_only.c"
for std in c90 c99 c11; do
    "$CC" -std=$std -pedantic -Wall -Wextra -Werror "${INC[@]}" -fsyntax-only "$OUT/header_only.c"
done
if command -v c++ > /dev/null; then
    c++ -x c++ -std=c++11 -pedantic -Wall -Wextra -Werror "${INC[@]}" -fsyntax-only \
        "$OUT/header_only.c"
fi

# The three designs side by side (each is single-threaded; the CI machine has two cores).
pids=()
for gov in scalar command; do
    python3 -m refgov.cli design --governor $gov --out "$OUT/$gov.bundle" \
        --golden "$OUT/$gov.golden" --emit-c "$OUT/c_$gov" > "$OUT/$gov.log" &
    pids+=($!)
done
python3 -m refgov.cli design --precision f32 --out "$OUT/f32.bundle" --golden "$OUT/f32.golden" \
    > "$OUT/f32.log" &
pids+=($!)
for pid in "${pids[@]}"; do
    wait "$pid"
done
target/release/examples/bad_bundles "$OUT/scalar.bundle" "$OUT/command.bundle" "$OUT/bad"
# The command bundle carries the certification: its golden decisions include certified plans
# (guarantee all_future, 0), which the C replay below must then return bit for bit.
python3 - "$OUT/command.golden" <<'PY'
import sys
import numpy as np
from refgov import deploy
g = deploy.read_golden(sys.argv[1])["records"]["guarantee"]
n = int(np.count_nonzero(g == 0))
assert n > len(g) // 2, f"command golden: only {n} of {len(g)} decisions are certified"
print(f"command golden: {n} of {len(g)} decisions follow a certified plan (all_future)")
PY

"$CC" "${CFLAGS[@]}" "${INC[@]}" -I"$OUT/c_scalar" tests/c/test_capi.c \
    "$OUT/c_scalar/refgov_design.c" "$LIB" "${LIBS[@]}" -o "$OUT/test_capi"
for gov in scalar command; do
    "$CC" "${CFLAGS[@]}" "${INC[@]}" -I"$OUT/c_$gov" tests/c/test_open_in.c \
        "$OUT/c_$gov/refgov_design.c" "$LIB" "${LIBS[@]}" -o "$OUT/open_in_$gov"
done

# The three valgrind runs side by side (each is single-threaded), each one's output kept apart
# and printed when it is waited for.
VG=(valgrind --quiet --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=definite,indirect)
"${VG[@]}" "$OUT/test_capi" "$OUT/scalar.bundle" "$OUT/scalar.golden" \
    "$OUT/command.bundle" "$OUT/command.golden" "$OUT/bad" "$OUT/f32.bundle" "$OUT/f32.golden" \
    > "$OUT/test_capi.txt" 2>&1 &
capi_pid=$!
declare -A vg_pid
for gov in scalar command; do
    valgrind --error-exitcode=1 --leak-check=full "$OUT/open_in_$gov" > "$OUT/open_in_$gov.txt" \
        2> "$OUT/vg_$gov.txt" &
    vg_pid[$gov]=$!
done

status=0
wait "$capi_pid" || status=1
cat "$OUT/test_capi.txt"
if [ $status != 0 ]; then
    echo "test_capi failed (valgrind or its checks; output above)" >&2
    exit 1
fi
for gov in scalar command; do
    status=0
    wait "${vg_pid[$gov]}" || status=1
    cat "$OUT/open_in_$gov.txt"
    if [ $status != 0 ]; then
        cat "$OUT/vg_$gov.txt"
        exit 1
    fi
    if ! grep -q "total heap usage: 0 allocs, 0 frees, 0 bytes allocated" "$OUT/vg_$gov.txt"; then
        echo "refgov_open_in ($gov): the program allocated:" >&2
        grep "total heap usage" "$OUT/vg_$gov.txt" >&2
        exit 1
    fi
    echo "open_in ($gov design, --emit-c, static buffer): 0 heap allocations (valgrind)"
done
