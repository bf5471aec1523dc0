#!/usr/bin/env bash
# The paper's designs as bundles, `refgov design` as a user runs it (the command design
# certified): the one committed copy, read by benches/benches/capi.rs, the C ABI's no-panic
# example and the fuzz targets (fuzz/src/design.rs embeds these files), and the command design
# with issue 11's limits for the fuzz target step_command_limits. Also writes the one fuzz seed
# made from them, fuzz/corpus/bundle_load/raw_paper_scalar (the bundle_load mode byte 0, then
# scalar.bundle). Regenerate after a bundle format or design change (needs the refgov package
# installed):
#   bash crates/refgov-capi/tests/data/regenerate.sh
set -euo pipefail
cd "$(dirname "$0")"
python3 -m refgov.cli design --governor scalar --out scalar.bundle
python3 -m refgov.cli design --governor command --out command.bundle
# Issue 11's three limits (the fuzz target step_command_limits): stroke, speed, force rate.
python3 -m refgov.cli design --governor command --stroke 72e-6 --v-max 7.5e-3 --du-max 2 \
    --out command_limits.bundle
{ printf '\0'; cat scalar.bundle; } > ../../../../fuzz/corpus/bundle_load/raw_paper_scalar
