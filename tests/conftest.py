"""Fixtures shared by several test files: a `refgov reproduce` run into a temporary folder
(tests/test_cli.py, tests/test_reproduce_10khz.py) and the real-time loop on the ideal stage
(tests/test_rt*.py)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from refgov import cli
from refgov._core import run_loop
from refgov.stage import StageParams

#: Methods `refgov reproduce` runs (the paper's limits, the variants and beyond, on by default).
REPRODUCE_METHODS = frozenset(
    {
        "conventional1",
        "proposed1",
        "conventional2",
        "proposed2",
        "conventional2_backcalc",
        "conventional2_conditional",
        "proposed2_literal",
        "proposed2_positive_only",
        "proposed2_fallback_hold",
        "proposed2_fallback_rbar",
        "proposed2_srg",
        "command",
        "command_rt",
        "command_constant",
    }
)


@dataclass(frozen=True)
class Reproduced:
    """One `refgov reproduce` run: its exit status, the folder it wrote into (figures in
    ``out / "img"`` when asked for), the JSON report and the traces (None when not asked for)."""

    rc: int
    out: Path
    doc: dict[str, Any]
    traces: Any


@pytest.fixture(scope="session")
def reproduce_methods() -> frozenset[str]:
    """The method keys of `refgov reproduce`'s JSON report."""
    return REPRODUCE_METHODS


@pytest.fixture(scope="session")
def reproduce(tmp_path_factory) -> Callable[..., Reproduced]:
    """Run ``refgov reproduce *args --json FILE`` (plus ``--out DIR`` with ``figures``, plus
    ``--traces FILE`` with ``traces``) in a fresh temporary folder, in this process."""

    def run(*args: str, figures: bool = False, traces: bool = False) -> Reproduced:
        out = tmp_path_factory.mktemp("repro")
        js, npz = out / "r.json", out / "t.npz"
        argv = ["reproduce", *args]
        if figures:
            argv += ["--out", str(out / "img")]
        argv += ["--json", str(js)]
        if traces:
            argv += ["--traces", str(npz)]
        rc = cli.main(argv)
        doc = json.loads(js.read_text()) if js.exists() else {}
        return Reproduced(rc, out, doc, np.load(npz) if traces and npz.exists() else None)

    return run


@pytest.fixture(scope="session")
def ideal_loop() -> Callable[..., dict[str, Any]]:
    """``run_loop`` on the ideal stage (every non-ideality off) with the velocity estimate
    compensated by T / (2 M), exact for the rigid body: what the sampled closed loop computes."""
    stage = StageParams.ideal()

    def run(cl, w: np.ndarray, governor=None, **kw: Any) -> dict[str, Any]:
        k = cl.controller
        return run_loop(
            stage.as_dict(),
            k.ac,
            k.bc,
            k.cc,
            k.dc,
            w,
            governor=governor,
            velocity_comp=cl.plant.ts / (2 * stage.mass),
            **kw,
        )

    return run
