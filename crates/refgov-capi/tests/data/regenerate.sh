#!/usr/bin/env bash
# The paper's designs as bundles, `refgov design` as a user runs it (the command design
# certified): the one committed copy, read by benches/benches/capi.rs, the C ABI's no-panic
# example and the fuzz targets (fuzz/src/design.rs embeds these files), and the command design
# with issue 11's limits for the fuzz target step_command_limits. Also writes the fuzz seeds
# made from them, fuzz/corpus/bundle_load/raw_paper_scalar (the bundle_load mode byte 0, then
# scalar.bundle), and a small certified command design's seeds (below). Regenerate after a bundle format or design change (needs the refgov package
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
# A small certified command design (the paper's loop, two one-sample blocks: nz 2, 8 hinge
# rows, 4 of them deadline rows, 152 terminal rows, 10 kB): the capi target's command governor (fuzz/src/design.rs,
# SMALL_COMMAND) and bundle_load / capi_open seeds, so the C entry points and the reader are
# fuzzed on a certified bundle at a small fraction of the paper design's solve.
python3 - ../../../../fuzz/corpus <<'PY'
import sys
from pathlib import Path

from refgov import _core
from refgov import command as cg
from refgov.deploy import loop_blocks
from refgov.study import StudyParams, design_loop

cl, _, rows = design_loop(StudyParams())
cmd = cg.design_command_governor(cl, 6.0, admissible=rows, blocks=(1, 1))
kw = cg.core_governor_kwargs(cmd, max_iter=10)
bundle = bytes(
    _core.write_command_bundle(
        **kw,
        a_loop=cl.a,
        b_loop=cl.b,
        c_loop=cl.c,
        ts=cl.ts,
        provenance={"governor": "command", "blocks": "1,1", "purpose": "fuzz seed"},
        loop_blocks=loop_blocks(cl),
    )
)
corpus = Path(sys.argv[1])
for name, mode in [
    ("bundle_load/raw_command_certified_nz2", 0),
    ("bundle_load/sealed_command_certified_nz2", 1),
    ("capi_open/command_certified_nz2_mode0", 0),
    ("capi_open/command_certified_nz2_mode1", 1),
    ("capi_open/command_certified_nz2_mode3", 3),
]:
    (corpus / name).write_bytes(bytes([mode]) + bundle)
PY
