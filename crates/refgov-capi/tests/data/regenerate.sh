#!/usr/bin/env bash
# The paper's designs as bundles, for the fuzz targets and their smoke test (fuzz/, tests/
# fuzz_smoke.rs). Regenerate after a bundle format change: bash crates/refgov-capi/tests/data/regenerate.sh
set -euo pipefail
cd "$(dirname "$0")"
python3 -m refgov.cli design --governor scalar --out scalar.bundle
python3 -m refgov.cli design --governor command --out command.bundle
