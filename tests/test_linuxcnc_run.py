"""examples/linuxcnc/run.sh end to end: the governor in LinuxCNC's servo thread (issue 10).

Runs the three configurations in halrun and checks result.json (computed from the halsampler
logs, not from refgov's own report) against the issue's bars. Skipped, with the reason, when
LinuxCNC or the build tools are missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

# One HAL session at a time: under pytest-xdist both LinuxCNC files run on one worker.
pytestmark = pytest.mark.xdist_group("linuxcnc")

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "examples" / "linuxcnc" / "run.sh"
MISSING = [t for t in ("halrun", "halcompile", "cargo", "cc", "make") if shutil.which(t) is None]


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> dict:
    if MISSING:
        pytest.skip(f"LinuxCNC scenario skipped: {', '.join(MISSING)} not installed")
    from refgov import _core

    if not (ROOT / "crates" / "refgov-capi").is_dir() or not hasattr(_core, "write_scalar_bundle"):
        pytest.skip("LinuxCNC scenario skipped: this tree has no C ABI crate or bundle writer")
    if os.geteuid() != 0 and not os.access("/usr/lib/linuxcnc/modules", os.W_OK):
        pytest.skip("LinuxCNC scenario skipped: installing HAL modules needs root")
    out = tmp_path_factory.mktemp("linuxcnc")
    env = dict(os.environ, PYTHON=sys.executable)
    proc = subprocess.run(
        ["bash", str(RUN), str(out), "2"], env=env, capture_output=True, text=True, timeout=1500
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads((out / "result.json").read_text())
    data["_out"] = str(out)
    return data


def test_governed_keeps_the_limit_without_clipping(result: dict) -> None:
    g = result["governed"]
    assert g["samples_over_limit"] == 0, g
    assert g["max_abs_u"] <= 6.0 * (1 + 1e-9)
    assert g["pid_saturated_samples"] == 0, "LinuxCNC's maxoutput acted"


def test_governed_settles_as_refgov_predicts(result: dict) -> None:
    g = result["governed"]
    assert g["settling_s"] is not None and g["model_settling_s"] is not None
    assert abs(g["settling_s"] / g["model_settling_s"] - 1.0) <= 0.02, g
    assert g["settling_s"] < 0.6 * result["conv2"]["settling_s"]


def test_conventional_configurations(result: dict) -> None:
    c1, c2 = result["conv1"], result["conv2"]
    assert c1["max_abs_u"] > 6.0 and c1["samples_over_limit"] > 0  # the unconstrained pid
    assert c2["pid_saturated_samples"] > 0 and c2["samples_over_limit"] == 0  # LinuxCNC clips
    assert c2["settling_s"] > c1["settling_s"]  # clipping costs settling time (windup)
    for c in (c1, c2):
        assert abs(c["settling_s"] / c["model_settling_s"] - 1.0) <= 0.02


def test_tsv_files(result: dict) -> None:
    for config in ("conv2", "conv1", "governed"):
        lines = (Path(result["_out"]) / f"{config}.tsv").read_text().splitlines()
        assert lines[0].split("\t") == ["t", "position", "u", "r"]
        rows = [list(map(float, line.split("\t"))) for line in lines[1:]]
        assert len(rows) == result[config]["samples"] + result[config]["impulse_sample"]
        over = sum(abs(r[2]) > 6.0 * (1 + 1e-9) for r in rows)
        assert over == result[config]["samples_over_limit"]
