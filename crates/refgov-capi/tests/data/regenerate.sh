#!/usr/bin/env bash
# The paper's designs as bundles: the one committed copy, read by benches/benches/capi.rs and
# the fuzz targets (fuzz/src/design.rs embeds these files). Also writes the one fuzz seed made from them, fuzz/corpus/bundle_load/
# raw_paper_scalar (the bundle_load mode byte 0, then scalar.bundle). Regenerate after a bundle
# format change (needs the refgov package installed):
#   bash crates/refgov-capi/tests/data/regenerate.sh
set -euo pipefail
cd "$(dirname "$0")"
python3 -m refgov.cli design --governor scalar --out scalar.bundle
python3 -m refgov.cli design --governor command --out command.bundle
{ printf '\0'; cat scalar.bundle; } > ../../../../fuzz/corpus/bundle_load/raw_paper_scalar
