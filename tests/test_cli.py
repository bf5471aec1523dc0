"""The ``refgov`` console script (refgov.cli)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from refgov import cli
from refgov.command import RT_MAX_ITER


@pytest.fixture(scope="module")
def reproduced(reproduce):
    return reproduce(figures=True)


def test_reproduce_json_schema(reproduced, reproduce_methods) -> None:
    assert reproduced.rc == 0
    doc = reproduced.doc
    assert {"parameters", "kappa", "rows", "methods"} <= set(doc)
    assert doc["parameters"] == {
        "mass": 14.0,
        "pole_hz": 10.0,
        "ts": 0.001,
        "impulse": 100.0,
        "u_lim": 6.0,
        "horizon": 3,
        "beta": 10.0,
        "kappa": "auto",
        "tol": 1e-06,
        "duration": 3.0,
        # the limits beyond |u| and the disturbance's width are off by default
        "stroke": None,
        "v_max": None,
        "du_max": None,
        "impulse_width": None,
        "u_min": None,
    }
    assert doc["least_peaks"] is None
    assert isinstance(doc["kappa"], int) and doc["kappa"] > 0
    assert set(doc["rows"]) == {"raw", "pruned"}
    assert 0 < doc["rows"]["pruned"] <= doc["rows"]["raw"] == 2 * (doc["kappa"] + 1)
    assert set(doc["methods"]) == reproduce_methods
    b = doc["time_optimal_s"]
    assert isinstance(b, float) and b > 0.0
    for key, m in doc["methods"].items():
        assert {"settling_s", "max_abs_u", "peak_error_m", "ratio_to_bound"} <= set(m), key
        if m["settling_s"] is None:
            assert m["ratio_to_bound"] is None, key
        else:
            assert m["ratio_to_bound"] == pytest.approx(m["settling_s"] / b, rel=1e-12), key
    for key in ("command", "command_rt"):
        assert doc["methods"][key]["max_abs_u"] <= 6.0 * (1 + 1e-9)
        assert doc["methods"][key]["samples_over_limit"] == 0
        assert doc["methods"][key]["ratio_to_bound"] <= 1.2
    assert doc["methods"]["command_constant"]["max_abs_u"] <= 6.0 * (1 + 1e-9)
    assert doc["methods"]["proposed2"]["settling_s"] <= 0.100
    assert doc["methods"]["proposed2"]["max_abs_u"] <= 6.0 * (1 + 1e-9)
    assert doc["methods"]["proposed2_literal"]["settling_s"] is None  # null, not a number


def test_reproduce_writes_figures(reproduced) -> None:
    out = reproduced.out
    pngs = sorted(p.name for p in (out / "img").glob("*.png"))
    assert pngs == ["fig3_conv1_vs_prop1.png", "fig5_conv2_vs_prop2.png", "fig_beyond.png"]
    for p in (out / "img").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000


def test_reproduce_prints_the_table(capsys) -> None:
    assert cli.main(["reproduce", "--duration", "0.5"]) == 0
    text = capsys.readouterr().out
    for needle in ("Conventional 1", "Proposed 2", "paper sim", "paper exp", "kappa = ", "89.2"):
        assert needle in text
    # The bound has a row (ratio 1) and every method a ratio to it.
    lines = text.splitlines()
    (row,) = [ln for ln in lines if ln.startswith("time-optimal bound (LP), |u| <= u_lim")]
    bound_ms = float(row.split()[6])
    assert 30.0 < bound_ms < 45.0 and row.split()[7] == "1"
    assert "/ bound" in text
    (cg,) = [ln for ln in lines if ln.startswith("Planned command governor ")]
    settle_ms, ratio = float(cg.split()[3]), float(cg.split()[4])
    assert ratio == pytest.approx(settle_ms / bound_ms, abs=2e-3) and ratio <= 1.2
    for label in (f"Planned CG, {RT_MAX_ITER} iterations (RT)", "CG, one constant reference"):
        assert label in text


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--mass", "-14"], "--mass"),
        (["--mass", "nan"], "--mass"),
        (["--u-lim", "0"], "--u-lim"),
        (["--u-lim", "-6"], "--u-lim"),
        (["--horizon", "0"], "--horizon"),
        (["--pole-hz", "300"], "--pole-hz"),  # unstable closed loop
        (["--ts", "inf"], "--ts"),
        (["--impulse", "nan"], "--impulse"),
        (["--beta", "0"], "--beta"),
        (["--beta", "1e13"], "--beta"),
        (["--kappa", "-1"], "--kappa"),
        (["--kappa", "3"], None),  # valid: a fixed kappa
        (["--duration", "0"], "--duration"),
        (["--tol", "abc"], "--tol"),
    ],
)
def test_bad_parameters_give_one_line_and_exit_2(args, flag, capsys) -> None:
    if flag is None:
        assert cli.main(["reproduce", "--duration", "0.05", *args]) == 0
        return
    assert cli.main(["reproduce", *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert flag in err and "Traceback" not in err


def test_console_script_exit_status_and_no_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "refgov.cli", "reproduce", "--mass", "-1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        "refgov reproduce: error: --mass: must be a positive finite number, got -1.0"
    )
    assert proc.stdout == ""


def test_subcommands_register_with_one_line(monkeypatch, capsys) -> None:
    def add_hello(sub) -> None:
        p = sub.add_parser("hello")
        p.add_argument("--name", default="stage")
        p.set_defaults(func=lambda a: print(f"hello {a.name}") or 0)

    monkeypatch.setattr(cli, "SUBCOMMANDS", [*cli.SUBCOMMANDS, ("hello", add_hello)])
    assert cli.main(["hello", "--name", "x"]) == 0
    assert capsys.readouterr().out.strip() == "hello x"
    # A lazily imported entry whose module is missing does not break the other commands.
    monkeypatch.setattr(
        cli, "SUBCOMMANDS", [*cli.SUBCOMMANDS, ("ghost", "refgov.no_such_module:add_parser")]
    )
    assert cli.main(["reproduce", "--duration", "0.05"]) == 0
