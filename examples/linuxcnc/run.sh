#!/usr/bin/env bash
# Runs refgov's LinuxCNC scenario headless: the paper's 14 kg stage (HAL blocks), LinuxCNC's
# pid at 1 kHz and a 100 N one-period impulse, in three configurations:
#   conv2     pid alone, maxoutput = 6 N (LinuxCNC clips: the paper's Conventional 2)
#   conv1     pid alone, no limit
#   governed  refgov in front of the pid (maxoutput = 6 N kept as a never-acting backstop)
# Writes OUTDIR/<config>.tsv (t position u r), OUTDIR/result.json, and the raw logs.
#
# usage: examples/linuxcnc/run.sh OUTDIR [SECONDS]     (SECONDS after the impulse, default 3)
# Needs LinuxCNC (apt-get install linuxcnc-uspace linuxcnc-uspace-dev), cargo, a C compiler
# and refgov installed in the python3 on PATH (pip install .). Builds the C library, the HAL
# modules (installed into LinuxCNC's module folder: run as root or with write access) and
# the bundle itself.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
[ $# -ge 1 ] || { echo "usage: $0 OUTDIR [SECONDS]" >&2; exit 2; }
mkdir -p "$1"
OUT="$(cd "$1" && pwd)"
SECONDS_AFTER="${2:-3}"
PY="${PYTHON:-python3}"

for tool in halrun halcompile halsampler cargo cc make; do
    command -v "$tool" > /dev/null || {
        echo "run.sh: $tool not found (LinuxCNC: apt-get install linuxcnc-uspace linuxcnc-uspace-dev)" >&2
        exit 2
    }
done
"$PY" -c "import refgov.linuxcnc" 2> /dev/null || {
    echo "run.sh: refgov is not importable by $PY (pip install . in $ROOT)" >&2
    exit 2
}

echo "run.sh: building librefgov_capi.a, the HAL modules and the bundle"
(cd "$ROOT" && CARGO_BUILD_JOBS="${CARGO_BUILD_JOBS:-1}" cargo build --quiet --release -p refgov-capi)
make -s -C "$HERE" all
cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic -o "$OUT/tsc_hz" "$HERE/tsc_hz.c"
"$PY" -m refgov.linuxcnc design --out "$OUT/governed.rgb"

# halrun refuses root unless RTAPI_UID names an unprivileged uid and RTAPI_FIFO_PATH (the
# master's socket) lies in a folder that uid can write.
if [ "$(id -u)" = 0 ]; then
    RTDIR="$(mktemp -d /tmp/refgov-rtapi-XXXXXX)"
    chmod 755 "$RTDIR"
    chown nobody "$RTDIR"
    export RTAPI_UID="$(id -u nobody)" RTAPI_FIFO_PATH="$RTDIR/rtapi_fifo"
    trap 'rm -rf "$RTDIR"' EXIT
    # rtapi_app loads the component (and reads the bundle) as that uid: OUTDIR may be private
    # to root (pytest's tmp folders are 0700), so the component reads a copy it can reach.
    install -m 644 "$OUT/governed.rgb" "$RTDIR/governed.rgb"
    export REFGOV_BUNDLE="$RTDIR/governed.rgb"
else
    export REFGOV_BUNDLE="$OUT/governed.rgb"
fi

# 20 quiet periods before the impulse (stage.hal), then SECONDS_AFTER seconds.
SAMPLES=$((20 + SECONDS_AFTER * 1000))
for config in conv2 conv1 governed; do
    session="$OUT/$config.session.hal"
    {
        echo "loadrt threads name1=servo period1=1000000"
        echo "source $config.hal"
        echo "source record.hal"
        if [ "$config" = governed ]; then
            echo "net refgov-status refgov.0.status => sampler.0.pin.11"
            echo "net refgov-guarantee refgov.0.guarantee => sampler.0.pin.12"
            echo "net refgov-time refgov.0.time => sampler.0.pin.15"
        fi
        echo "start"
        echo "loadusr -w halsampler -n $SAMPLES $OUT/$config.raw"
        echo "show thread"
        echo "show param *.tmax"
        echo "stop"
    } > "$session"
    echo "run.sh: $config ($SAMPLES servo periods)"
    if ! (cd "$HERE" && timeout 300 halrun -f "$session" > "$OUT/$config.halrun.log" 2>&1); then
        cat "$OUT/$config.halrun.log" >&2
        echo "run.sh: halrun failed for $config (log above)" >&2
        exit 1
    fi
done
"$PY" -m refgov.linuxcnc analyze "$OUT" --tsc-hz "$("$OUT/tsc_hz")"
echo "run.sh: wrote $OUT/result.json"
