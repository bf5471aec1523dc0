"""The bounds solver's cost model and the real-time step's work bound (issue 11).

The data-independent instruction counts of one step of the command governor's bounds solver,
as functions of the design's dimensions only (callgrind ``Ir`` of the release build, per-call
figures scaled by each kernel's own dimension): :func:`work_bound`, the model with every cap
of ``crates/refgov-core/src/command/newton.rs`` reached in every iteration (docs/beyond.md,
"The capped iteration and its bound (issue 11, eighth pass)"), and :func:`fixed_bound`, the
step's work outside the solver's iterations (form, the objective passes, the deadline, the
certification; "The fixed part of the step (issue 11, ninth pass)"). The real-time work budget
of :func:`refgov.command.rt_work_budget` is set from these ("A bound that fits 20 us: the
real-time work budget (issue 11, eleventh pass)"); ``scripts/command_design_sweep.py`` and
``scripts/command_work_budget.py`` import them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Callgrind instructions per call of the bounds solver's kernels on the default design
#: (docs/beyond.md, "The bounds solver's cost model and its fixed caps": R = 162 rows in the
#: solve, nz = 21), with the size each scales with (the worst case: every row active and
#: switching, every cap reached).
KERNELS_AT = {"rows": 162, "nz": 21}

#: The bounds solver's caps per iteration (crates/refgov-core/src/command/newton.rs, the
#: constants of the same names; docs/beyond.md, "The capped iteration and its bound").
FIX_ROUNDS, MAX_PIECES, PATH_EVALS, MAX_SWITCHING = 5, 3, 8, 48
MAX_CROSSINGS = MAX_PIECES - 1


def line_point_cost(n: int) -> float:
    """Instructions of one line evaluation over ``n`` switching rows (``line_point``,
    callgrind, 100 calls each at n = 0, 48 and 160: 92 + 16.3 n)."""
    return 92.0 + 16.3 * n


def update_cost(entries: int) -> float:
    """Instructions of one rank-one update of the packed Newton matrix over ``entries`` entries
    of its triangle (``sync_newton_matrix``'s axpy: 0.4 k for the full 231 at nz 21)."""
    return 40.0 + 1.6 * entries


def line_fixed_cost(rows: int) -> float:
    """Instructions of one classification pass of the path search (``line_fixed``) over
    ``rows`` rows, its worst case (callgrind, 100 calls at 160 rows: every row switching and
    112 of them past the cap, 7.5 k with the test of four rows at a time in front of the
    classification and the counts of the piece's refund, newton.rs test
    ``line_fixed_worst_case``; 7.3 k before the refund's counts, 6.9 k before the block
    test)."""
    return 100.0 + 47.0 * rows


def packed_extents(a: np.ndarray) -> list[int]:
    """Per row of ``a`` (rows x nz), the entries of the packed triangle its rank-one update
    touches (rows and columns first..last of its nonzero entries: newton.rs ``extent``)."""
    out = []
    for row in np.asarray(a):
        nzi = np.flatnonzero(row)
        if nzi.size == 0:
            out.append(0)
            continue
        first, last = int(nzi[0]), int(nzi[-1])
        out.append((last + 1) * (last + 2) // 2 - first * (first + 1) // 2)
    return out


def _delete_cost(k: int, p: int) -> int:
    """newton.rs ``delete_cost``: deleting position p of a k x k factor (fitted to callgrind)."""
    r = max(k - (p + 1), 0)
    return 50 + 100 * r + 11 * r * r + r * p


def _refactor_cost(first: int, k: int) -> int:
    """newton.rs ``refactor_cost``: factoring rows first..k, gathers included (fitted)."""
    return sum((9 * i * i) // 4 + 47 * i + 86 for i in range(first, k))


def shrink_rounds_cost(nz: int, rounds: int, margin: float = 1.05) -> float:
    """The worst total of ``rounds`` shrinking fixed-set rounds from a factor of size ``nz``
    [instructions]: each removes m >= 1 variables at the factor's front (where both options
    cost most: deletions of r = k - m rows below, or the refactor from row 0), takes the cheaper
    of the two estimates (as ``shrink_factor`` does; ``margin`` for their fit) and solves at the
    new size (forward + backward, 3.9 k at 21, by k^2); a maximum over the removed counts by
    dynamic programming over the factor size (docs/beyond.md, "The fixed-set rounds on one
    factor": 60 k for 7 rounds at nz 21, this recursion 58.6 k with margin 1)."""
    memo: dict[tuple[int, int], float] = {}

    def worst(r: int, k: int) -> float:
        if r == 0 or k == 0:
            return 0.0
        if (r, k) not in memo:
            best = 0.0
            for m in range(1, k + 1):
                n = k - m
                dele = sum(_delete_cost(k - (m - 1 - p), p) for p in range(m))
                cost = margin * min(dele, _refactor_cost(0, n)) + 3.9e3 * (n / 21) ** 2
                best = max(best, cost + worst(r - 1, n))
            memo[(r, k)] = best
        return memo[(r, k)]

    return worst(rounds, nz)


def carry_cost(nz: int) -> float:
    """Instructions of the bounds solver's carried set per iteration, its worst case
    (newton.rs ``next_carry``, its charge ``150 + 20 nz + held (40 + 24 k)`` with ``held`` of
    the ``nz`` variables held at a bound and ``k = nz - held`` free, maximized over ``held``;
    docs/beyond.md, "Fewer fixed-set rounds (issue 11, tenth pass)")."""
    return float(max(150 + 20 * nz + h * (40 + 24 * (nz - h)) for h in range(nz + 1)))


def work_bound(
    rows: int,
    nz: int,
    max_iter: int,
    certify: float = 9.6e3,
    primaries: int | None = None,
    caps: dict[str, int] | None = None,
    extents: list[int] | None = None,
) -> dict[str, float]:
    """The bounds solver's data-independent instruction bound per step [instructions], scaled
    from the per-call figures at the default design's size (:data:`KERNELS_AT`) with each
    kernel's own dimension: ``form + 2 evaluate + certification + max_iter x [gradient + sync +
    rounds + path + MAX_PIECES (line_fixed + 2 line_point) + MAX_CROSSINGS crossings +
    PATH_EVALS line_point + carry]``, every line evaluation over at most ``MAX_SWITCHING`` rows
    (docs/beyond.md, "The capped iteration and its bound (issue 11, eighth pass)").

    ``rows``: rows of the solve (the design's rows less its simple |u| bounds), ``certify``:
    the certification's fixed cost (9.6 k at 1 ms, 44.7 k at 0.1 ms, measured).
    ``primaries``: kept for the sweep files' ``bound_pass6`` (the sixth pass marked itself by
    it; the formula is the same): still one rank-one update per changed row (``rows``: a
    pair's rows share one packed outer product, not the update). The rounds: one
    factorization and solve from scratch (21.7 k at nz 21, by nz^2) and ``FIX_ROUNDS - 1``
    shrinking rounds (:func:`shrink_rounds_cost`). ``caps``: other values of the caps
    (``rounds``, ``pieces``, ``evals``, ``switching``, ``crossings``, and ``updates``, the
    rank-one updates per iteration, ``rows`` in the solver) for the comparison table of
    docs/beyond.md; the solver's own by default. ``extents``: per row of the solve, the packed
    entries its update touches (:func:`packed_extents`, fixed by the design's structure; the
    largest ``updates`` of them are paid); None: the full triangle for every row."""
    del primaries  # the same formula either way (see above)
    c = {
        "rounds": FIX_ROUNDS,
        "pieces": MAX_PIECES,
        "evals": PATH_EVALS,
        "switching": MAX_SWITCHING,
        "crossings": MAX_CROSSINGS,
        "updates": rows,
        **(caps or {}),
    }
    r0, n0 = KERNELS_AT["rows"], KERNELS_AT["nz"]
    rn = (rows * nz) / (r0 * n0)  # one pass over the rows
    sq = (nz**2) / (n0**2)
    rr = rows / r0
    lp = line_point_cost(min(c["switching"], rows))
    full = (nz * (nz + 1)) // 2
    ext = sorted(extents if extents is not None else [full] * rows, reverse=True)
    per_iter = {
        "gradient": 8.9e3 * rn,
        "sync": 5e3 * rr + sum(update_cost(e) for e in ext[: c["updates"]]),
        "rounds": 21.7e3 * sq + shrink_rounds_cost(nz, c["rounds"] - 1),
        "path": 6e3 * rn,
        "pieces": c["pieces"] * (line_fixed_cost(rows) + 2 * lp) + c["crossings"] * 1e3 * rr,
        "evals": c["evals"] * lp,
        "carry": carry_cost(nz),
    }
    fixed = 4.2e3 * rn + 2 * 10.2e3 * (rows * nz + nz * nz) / (r0 * n0 + n0 * n0) + certify
    it = sum(per_iter.values())
    return {"fixed": fixed, "per_iteration": it, "bound": fixed + max_iter * it, **per_iter}


def is_bound(data: dict[str, Any]) -> np.ndarray:
    """Per row of a design's ``a`` (``data``: its ``a``, ``bx``, ``br``, as arrays or lists),
    whether it is a simple bound of one variable (no state or r* term)."""
    a, bx, br = np.asarray(data["a"]), np.asarray(data["bx"]), np.asarray(data["br"])
    one = np.sum(a != 0.0, axis=1) == 1
    out: np.ndarray = one & np.all(bx == 0.0, axis=1) & (br == 0.0)
    return out


def simple_bounds(data: dict[str, Any]) -> int:
    """Rows of an export that are simple bounds of one variable (no state or r* term): the
    bounds solver keeps them out of its row passes."""
    return int(np.sum(is_bound(data)))


def mirrored(data: dict[str, Any]) -> int:
    """Rows of the solve (not simple bounds) whose ``a`` row is the exact negation of an
    earlier one's (the band's pairs; the sixth pass's solver shares their products and
    updates)."""
    a = np.asarray(data["a"])[~is_bound(data)] + 0.0  # + 0.0: -0.0 as 0.0
    seen: set[bytes] = set()
    count = 0
    for row in a:
        if (0.0 - row).tobytes() in seen:
            count += 1
        seen.add(row.tobytes())
    return count


def fixed_bound(
    rows: int,
    nz: int,
    n: int,
    samples: int,
    outputs: int,
    terminal: int,
    brake: bool,
    solve_rows: int | None = None,
) -> dict[str, float]:
    """The step's work outside the bounds solver's iterations, its worst case by parts
    [instructions]: per part a count linear in that part's own dimensions, its coefficients
    above the callgrind per-call counts of the replays of the default design at 1 ms and
    0.1 ms and of the stroke / speed / rate / all-three designs (docs/beyond.md, "A bound that
    fits 20 us: the real-time work budget (issue 11, eleventh pass)"; "The fixed part of the
    step (issue 11, ninth pass)" for the parts). Each path the step can take is paid: ``form``
    (f, b, the deadline's weights), the two objective passes (at the warm start and in
    ``finish``), the deadline update, the warm start, two certification checks (the solver's
    plan, then the shifted one), each with its box rows per variable, ``x_N``, with limits
    other than u the plan's simulation over every sample, and the terminal test scanning every
    terminal row after every group's bound failed; the predictions and the held plan's copy;
    with limits other than u (``brake``) two braking tests of the fallback (each ``samples +
    1`` products of at most ``(n + outputs + 2) n`` multiply-adds).

    The paths the replays never take were driven on purpose and measured
    (``scripts/command_work_budget.py fixed-worst``; docs/beyond.md, "The fixed part's worst
    paths (issue 11, eleventh pass)"): the objective is evaluated up to three times (twice at
    the warm start when its objective is not finite, the second time from zero, and once more
    in ``finish`` when a deadline row lies near its tolerance), each pass over the solve's rows;
    the step's setup (the input test, the warm start's clamp and finiteness test, the
    decision) and the solve's rebuild of the Newton matrix after ``REBUILD_AFTER`` updates
    (outside the iterations, so not charged to the budget; its charge's formula, ``charge::
    rebuild``, as its bound) are paid too.

    ``rows``: the design's rows (all of ``a``), ``nz``: its variables, ``n``: closed-loop
    states, ``samples``: the plan's horizon in samples, ``outputs``: the certified outputs
    (``check``'s ``cz`` rows), ``terminal``: the terminal set's rows, ``solve_rows``: the rows
    of the solve (``rows`` less the simple bounds; default ``rows``)."""
    sr = rows if solve_rows is None else solve_rows
    # One objective pass (`Newton::evaluate`, over the solve's rows): 4,374 instructions at 82
    # rows, 9,996 at 242, 15,376 at 402 (nz 13), every pass 1.12-1.15x below this.
    evaluate = 1300.0 + 3.0 * (sr * nz + nz * nz)
    scan = 200.0 + 1.2 * (n + 2) * terminal + 60.0 * (terminal // 64 + 1)
    simulate = 5.0 * samples * n * nz if brake else 0.0
    check = 600.0 + 12.0 * nz * outputs * n + simulate + scan
    # Coefficients against the largest count over every driven path (fixed-worst, main
    # 4596d7c): form 2,532 / 9,612 / 19,187 at 108 / 428 / 748 rows (1.20-1.25x below);
    # the rest of the step without the rebuild 2,798-8,896 (1.20-1.25x below deadline +
    # warm start + setup); the rebuild measured up to about 8 per row of the solve (memset's
    # rep stosb, counted per byte); copies 1,245 / 2,170 at 80 / 800 samples (1.16-1.20x).
    parts = {
        "form": 300.0 + 5.0 * rows * (n + 1) + 3.0 * nz * n,
        "evaluate": 3 * evaluate,
        "deadline": 500.0 + 12.0 * rows,
        "warm_start": 600.0,
        "setup": 1000.0,
        "rebuild": 100.0 + 10.0 * (nz * (nz + 1) // 2 + sr),
        "checks": 2 * check,
        "copies": 1000.0 + 20.0 * n * n + 1.6 * samples,
        "brake": 2 * (samples + 1) * (3.0 * (n + outputs + 2) * n + 10.0 * (outputs + n))
        if brake
        else 0.0,
    }
    return {"fixed": sum(parts.values()), **parts}


def design_dims(design: Any) -> dict[str, Any]:
    """The dimensions the bounds (:func:`work_bound`, :func:`fixed_bound`) take, from a
    :class:`refgov.command.CommandDesign` (or an export's dict with the same keys): rows of
    the solve (the design's rows less its simple bounds), their packed extents, the design's
    rows, variables, states, horizon samples, certified outputs and terminal rows."""

    def get(key: str) -> Any:
        return design.get(key) if isinstance(design, dict) else getattr(design, key)

    a, bx, br = np.asarray(get("a")), np.asarray(get("bx")), np.asarray(get("br"))
    bound = is_bound({"a": a, "bx": bx, "br": br})
    check = get("check")
    n = int(np.asarray(get("l_row")).size)
    if check is None:
        samples, outputs, terminal = int(sum(get("blocks"))), 1, 0
    else:
        samples = int(np.asarray(check["block_of"]).size)
        outputs = int(np.atleast_2d(np.asarray(check["cz"])).shape[0])
        terminal = int(np.asarray(check["tg"]).size)
    return {
        "solve_rows": int(np.sum(~bound)),
        "extents": packed_extents(a[~bound]),
        "rows": int(a.shape[0]),
        "nz": int(a.shape[1]),
        "n": n,
        "samples": samples,
        "outputs": outputs,
        "terminal": terminal,
    }


def step_bounds(design: Any, max_iter: int) -> dict[str, float]:
    """The model's per-iteration work (:func:`work_bound`, every cap reached) and the fixed
    part's bound (:func:`fixed_bound`) of a design [instructions]."""
    d = design_dims(design)
    wb = work_bound(d["solve_rows"], d["nz"], max_iter, extents=d["extents"])
    fb = dims_fixed_bound(d)
    return {"per_iteration": wb["per_iteration"], "model": wb["bound"], "fixed": fb["fixed"]}


def dims_fixed_bound(d: dict[str, Any]) -> dict[str, float]:
    """:func:`fixed_bound` of a design's dimensions (:func:`design_dims`) [instructions]: the
    braking test's parts when the design certifies more outputs than |u| (limits beyond u)."""
    return fixed_bound(
        d["rows"],
        d["nz"],
        d["n"],
        d["samples"],
        d["outputs"],
        d["terminal"],
        d["outputs"] > 1,
        d["solve_rows"],
    )
