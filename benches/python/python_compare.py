"""Python-side speed comparison: the Rust core called from Python against pure NumPy.

Same inputs in one process (the paper's loop, its kappa = 75 rows for |u| <= 6 N, and the
states of the 100 N impulse response from ``benches/data/paper.json``):

1. one governor step: ``refgov._core.Governor.step`` against :class:`NumpyGovernor.step`
   (the same step vectorized over the rows with NumPy);
2. a 3000-sample closed-loop simulation with the governor in the loop:
   ``refgov._core.simulate`` (one batched call) against a Python loop over the NumPy step.

Usage: ``python benches/python/python_compare.py [--repeat 7] [--json FILE]``. Prints per-call times
(best of ``--repeat`` rounds, the four timed in turn in each round) and the ratios NumPy / Rust.
Targets (issue 4): step >= 10x, batched simulation >= 100x.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numpy_governor as ng  # noqa: E402

from refgov.models import ClosedLoop, paper_loop  # noqa: E402

DATA = HERE.parent / "data" / "paper.json"
SIM_SAMPLES = 3000


@dataclass
class Inputs:
    """Everything both implementations get."""

    loop: ClosedLoop
    h: np.ndarray
    g: np.ndarray
    m: np.ndarray
    states: np.ndarray  # (N, 4): closed-loop states of the impulse response [m, m/s, -, -]
    w: np.ndarray  # (SIM_SAMPLES,) disturbance force per sample [N]


def inputs() -> Inputs:
    """The paper's loop with the benchmark rows and states."""
    data = json.loads(DATA.read_text())
    w = np.zeros(SIM_SAMPLES)
    w[0] = data["impulse"]
    return Inputs(
        loop=paper_loop(),
        h=np.array(data["h"]),
        g=np.array(data["g"]),
        m=np.array(data["m"]),
        states=np.array(data["states"]),
        w=w,
    )


def rust_governor(inp: Inputs):
    """``refgov._core.Governor`` with the defaults of the paper (horizon 3, beta 10)."""
    from refgov import _core

    lp = inp.loop
    return _core.Governor(lp.a, lp.b, lp.c, inp.h, inp.g, inp.m, current_rows=2)


def numpy_governor(inp: Inputs) -> ng.NumpyGovernor:
    """The NumPy twin of the same step."""
    lp = inp.loop
    return ng.NumpyGovernor(lp.a, lp.b, lp.c, inp.h, inp.g, inp.m)


def rust_simulate(inp: Inputs, gov) -> dict[str, np.ndarray]:
    """One batched call of ``refgov._core.simulate`` (governor in the loop)."""
    from refgov import _core

    gov.reset(0.0)
    return _core.simulate(**inp.loop.sim_blocks(), w=inp.w, governor=gov)


def numpy_simulate(inp: Inputs, gov: ng.NumpyGovernor) -> dict[str, np.ndarray]:
    """A Python loop over the NumPy step (same closed loop)."""
    gov.last_r = 0.0
    return ng.simulate_numpy(inp.loop, inp.w, gov)


def step_all(step, states: list[np.ndarray]) -> None:
    """Calls ``step(x, 0.0)`` on every state (a list of (4,) float64 arrays)."""
    for x in states:
        step(x, 0.0)


def best_per_call(fns: dict, calls: dict, repeat: int) -> dict[str, float]:
    """Best time per call (s) of each function over ``repeat`` rounds.

    The functions are timed in turn within each round, so that a change in the machine's load
    (it is shared) hits both sides of a ratio alike; each is run once untimed right before its
    timed run, so that it meets warm caches rather than the other side's leftovers.
    ``fns[k]()`` makes ``calls[k]`` calls.
    """
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeat):
        for key, fn in fns.items():
            fn()
            t0 = time.perf_counter()
            fn()
            best[key] = min(best[key], (time.perf_counter() - t0) / calls[key])
    return best


def compare(repeat: int = 7) -> dict[str, float]:
    """Runs both comparisons and returns the per-call times (s) and the ratios."""
    inp = inputs()
    rgov, ngov = rust_governor(inp), numpy_governor(inp)
    # The states as a controller would hand them over: one float64 array per sample.
    arr = [np.array(x) for x in inp.states]
    t = best_per_call(
        {
            "step_rust": lambda: step_all(rgov.step, arr),
            "step_numpy": lambda: step_all(ngov.step, arr),
            "sim_rust": lambda: [rust_simulate(inp, rgov) for _ in range(10)],
            "sim_numpy": lambda: numpy_simulate(inp, ngov),
        },
        {"step_rust": len(arr), "step_numpy": len(arr), "sim_rust": 10, "sim_numpy": 1},
        repeat,
    )
    return {
        "step_rust_s": t["step_rust"],
        "step_numpy_s": t["step_numpy"],
        "step_ratio": t["step_numpy"] / t["step_rust"],
        "sim_rust_s": t["sim_rust"],
        "sim_numpy_s": t["sim_numpy"],
        "sim_ratio": t["sim_numpy"] / t["sim_rust"],
        "states": len(arr),
        "sim_samples": SIM_SAMPLES,
        "rows": len(inp.g),
        "repeat": repeat,
    }


def main() -> None:
    """Prints the comparison (and writes it as JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    res = compare(args.repeat)
    res["python"] = platform.python_version()
    res["numpy"] = np.__version__
    print(
        f"paper case, {res['rows']} rows, {res['states']} states, Python {res['python']}, "
        f"NumPy {res['numpy']}"
    )
    print(f"Governor.step from Python : {res['step_rust_s'] * 1e6:8.3f} us/call")
    print(f"NumPy step                : {res['step_numpy_s'] * 1e6:8.3f} us/call")
    print(f"  ratio NumPy / Rust      : {res['step_ratio']:8.1f} x   (target >= 10 x)")
    print(f"_core.simulate, {SIM_SAMPLES} samples: {res['sim_rust_s'] * 1e3:8.3f} ms")
    print(f"Python loop over NumPy step : {res['sim_numpy_s'] * 1e3:8.3f} ms")
    print(f"  ratio NumPy / Rust        : {res['sim_ratio']:8.1f} x   (target >= 100 x)")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
