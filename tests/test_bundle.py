"""Design bundles from Python: design -> file -> load_design gives the same decisions bit for
bit, golden vectors, inspect, the static C export, and one-line errors for bad flags and files."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import refgov
from refgov import _core, cli, deploy

# Status codes of a runtime step (refgov_core::bundle::Step), from the Python names.
SCALAR_STATUS = {"admissible": 0, "fallback": 1, "invalid_input": 2, "inadmissible": 3}
GUARANTEE = {"all_future": 0, "current_sample": 1, "none": 2}
COMMAND_STATUS = {"converged": 0, "budget": 1, "invalid_input": 2, "stalled": 4}


@pytest.fixture(scope="module")
def scalar() -> deploy.Design:
    return deploy.design()


@pytest.fixture(scope="module")
def command() -> deploy.Design:
    return deploy.design(governor="command")


def _bits(a: float, b: float) -> bool:
    return np.float64(a).tobytes() == np.float64(b).tobytes()


def test_load_design_decides_like_the_design_bit_for_bit(
    scalar: deploy.Design, tmp_path: Path
) -> None:
    path = scalar.save(tmp_path / "p2.rgb")
    loaded = refgov.load_design(path)
    assert isinstance(loaded, _core.Governor)
    assert (loaded.n, loaded.rows, loaded.horizon) == (
        scalar.governor.n,
        scalar.governor.rows,
        scalar.governor.horizon,
    )
    x, r_star = deploy.golden_states(scalar)
    mem = scalar.governor
    seen = set()
    for xk, rk in zip(x, r_star, strict=True):
        a, b = loaded.step(xk, rk), mem.step(xk, rk)
        assert _bits(a.r, b.r) and _bits(a.alpha, b.alpha) and _bits(a.r_opt, b.r_opt)
        assert (a.status, a.guarantee) == (b.status, b.guarantee)
        seen.add(a.status)
    mem.reset()
    # The golden states reach the paper's fallback phase and the invalid-input path.
    assert {"admissible", "fallback", "invalid_input"} <= seen


def test_load_design_command_bit_for_bit(command: deploy.Design, tmp_path: Path) -> None:
    path = command.save(tmp_path / "cg.rgb")
    loaded = refgov.load_design(path)
    assert isinstance(loaded, _core.CommandGovernor)
    assert (loaded.n, loaded.nz, loaded.rows) == (4, command.info["nz"], command.info["rows"])
    mem = command.fresh_governor()
    # The bundle carries the certification: both certify, and decide alike bit for bit.
    assert loaded.certifies and mem.certifies
    x, r_star = deploy.golden_states(command)
    _same_command_decisions(loaded, mem, x, r_star)


def _same_command_decisions(
    loaded: _core.CommandGovernor, mem: _core.CommandGovernor, x: np.ndarray, r_star: np.ndarray
) -> dict[str, int]:
    """Steps both through the states; every field equal (floats bit for bit), the certified
    plans too. Returns the count of each guarantee."""
    seen: dict[str, int] = {}
    for xk, rk in zip(x, r_star, strict=True):
        a, b = loaded.step(xk, rk), mem.step(xk, rk)
        for key in ("r", "u", "r_c", "cost"):
            assert _bits(getattr(a, key), getattr(b, key)), key
        assert (a.iterations, a.status, a.deadline) == (b.iterations, b.status, b.deadline)
        assert (a.guarantee, a.shifted) == (b.guarantee, b.shifted)
        assert np.array_equal(loaded.plan(), mem.plan())
        pa, pb = loaded.certified_plan(), mem.certified_plan()
        assert (pa is None) == (pb is None)
        if pa is not None and pb is not None:
            assert np.array_equal(pa[0], pb[0]) and _bits(pa[1], pb[1])
        seen[a.guarantee] = seen.get(a.guarantee, 0) + 1
    return seen


@pytest.mark.parametrize(
    "limits",
    [{"u_min": -5.0}, {"v_max": 7.5e-3, "du_max": 2.0}],
    ids=["asymmetric_u", "speed_and_rate"],
)
def test_command_bundle_carries_every_limit_of_the_design(
    limits: dict[str, float], tmp_path: Path
) -> None:
    """A command design with limits beyond |u| <= u_lim: the bundle holds the certification
    data (every constrained output with its limits, the terminal set), the loaded governor
    certifies like the in-memory one, bit for bit, and keeps every limit on the model."""
    from refgov.study import StudyParams

    d = deploy.design(StudyParams(**limits), governor="command")
    check = d.kwargs["check"]
    arrays = d.info["arrays"]
    for key in ("cz", "dz", "ez", "lo", "hi", "th", "tg", "tm", "te"):
        assert np.array_equal(arrays[key], np.ravel(check[key])), key
    assert np.array_equal(arrays["block_of"], check["block_of"])
    lo, hi = arrays["lo"], arrays["hi"]
    if "u_min" in limits:
        assert (lo[0], hi[0]) == (-5.0, 6.0)  # the asymmetric u row, not |u| <= 6
    else:
        assert len(lo) == 1 + len(limits)  # u, v, du
    loaded = refgov.load_design(d.save(tmp_path / "cg.rgb"))
    assert loaded.certifies
    x, r_star = deploy.golden_states(d)
    seen = _same_command_decisions(loaded, d.fresh_governor(), x, r_star)
    assert seen.get("all_future", 0) > 0, seen
    # The loaded governor in the loop: the same trace, every limit kept at every sample.
    w = np.zeros(d.params.steps)
    w[0] = d.params.impulse
    runs = [
        dict(_core.simulate_command(**d.loop.sim_blocks(), w=w, governor=g, r_star=0.0))
        for g in (refgov.load_design(tmp_path / "cg.rgb"), d.fresh_governor())
    ]
    assert np.array_equal(runs[0]["r"], runs[1]["r"])
    u = np.asarray(runs[0]["u"])
    assert np.all(u >= lo[0] - 1e-9) and np.all(u <= hi[0] + 1e-9)
    if "du_max" in limits:
        assert np.max(np.abs(np.diff(np.concatenate([[0.0], u])))) <= 2.0 * (1 + 1e-9)
    if "v_max" in limits:
        v = np.asarray(runs[0]["x"])[:, 1]
        assert np.max(np.abs(v)) <= 7.5e-3 * (1 + 1e-9)


def test_golden_file_holds_the_designs_decisions(
    scalar: deploy.Design, command: deploy.Design, tmp_path: Path
) -> None:
    for d in (scalar, command):
        info = deploy.write_golden(d, tmp_path / f"{d.kind}.gold")
        g = deploy.read_golden(info["path"])
        rec = g["records"]
        assert g["kind"] == d.kind and g["design_id"] == d.design_id and g["n"] == 4
        n_trace, n_rand = deploy.GOLDEN_TRACE, deploy.GOLDEN_RANDOM
        assert len(rec) == n_trace + n_rand + 4
        assert info["bytes"] == 40 + len(rec) * (8 * 4 + 40)
        gov = d.fresh_governor()
        for k, row in enumerate(rec):
            dec = gov.step(row["x"], row["r_star"])
            assert _bits(row["r"], dec.r), k
            if d.kind == "scalar":
                assert _bits(row["alpha"], dec.alpha) and _bits(row["r_opt"], dec.r_opt)
                assert row["status"] == SCALAR_STATUS[dec.status]
                assert row["guarantee"] == GUARANTEE[dec.guarantee]
            else:
                assert _bits(row["r_opt"], dec.r_c)
                assert _bits(row["alpha"], dec.u / d.params.u_lim)
                assert row["status"] == COMMAND_STATUS[dec.status]
                assert row["guarantee"] == GUARANTEE[dec.guarantee]
        for key in ("r", "alpha", "r_opt"):
            assert np.all(np.isfinite(rec[key]))
        # The last four are the invalid inputs (NaN, +inf, -inf, r_star = NaN).
        assert list(rec["status"][-4:]) == [2, 2, 2, 2]
        assert np.isnan(rec["x"][-4, 0]) and np.isnan(rec["r_star"][-1])
        # The first records are the governed impulse response: a real trace, not noise.
        assert np.count_nonzero(rec["status"][:n_trace] == 1) > 0 or d.kind == "command"
        if d.kind == "command":
            # The certified command governor: most of the response follows certified plans.
            assert np.count_nonzero(rec["guarantee"][:n_trace] == 0) > n_trace // 2
        assert np.max(np.abs(rec["alpha"][: n_trace + n_rand])) > 0


def test_read_design_shows_what_the_design_put_in(scalar: deploy.Design, tmp_path: Path) -> None:
    info = deploy.read_design(scalar.save(tmp_path / "p2.rgb"))
    assert info["kind"] == "scalar" and info["precision"] == "f64"
    assert (info["n"], info["rows"], info["horizon"]) == (4, scalar.governor.rows, 3)
    assert info["u_lim"] == 6.0 and info["ts"] == 1e-3
    assert np.array_equal(info["arrays"]["h"].reshape(-1, 4), scalar.kwargs["h"])
    assert np.array_equal(info["arrays"]["a"].reshape(4, 4), scalar.loop.a)
    assert info["provenance"]["mass"] == "14.0"
    assert info["provenance"]["refgov_version"] == refgov.__version__
    assert info["options"]["fallback"] == "nearest" and info["options"]["beta"] == 10.0
    assert 0 < info["spectral_radius"] < 1
    assert abs(info["spectral_radius"] - scalar.loop.spectral_radius()) < 1e-9
    assert info["length"] == len(scalar.bundle)


def test_bundle_writer_refuses_bad_designs(scalar: deploy.Design) -> None:
    kw = dict(scalar.kwargs)
    with pytest.raises(ValueError, match="u_lim"):
        _core.write_scalar_bundle(**kw, u_lim=0.0, ts=1e-3)
    with pytest.raises(ValueError, match="^ts"):
        _core.write_scalar_bundle(**kw, u_lim=6.0, ts=-1.0)
    unstable = dict(kw, a=kw["a"] * 1.2)
    with pytest.raises(ValueError, match="not stable"):
        _core.write_scalar_bundle(**unstable, u_lim=6.0, ts=1e-3)
    with pytest.raises(ValueError, match="provenance"):
        _core.write_scalar_bundle(**kw, u_lim=6.0, ts=1e-3, provenance={"Bad Key": 1})
    with pytest.raises(ValueError, match="precision"):
        _core.write_scalar_bundle(**kw, u_lim=6.0, ts=1e-3, precision="f16")


def test_f32_bundle_holds_certified_rows_and_loads_as_the_f32_governor(
    scalar: deploy.Design,
) -> None:
    # Rounding the f64 rows to f32 would break the promise: an f32 bundle needs the state box
    # its rows are certified for (docs/precision.md; tests/test_precision.py has the rest).
    with pytest.raises(ValueError, match="x_box"):
        _core.write_scalar_bundle(**scalar.kwargs, u_lim=6.0, ts=1e-3, precision="f32")
    box = np.array([1e-3, 0.1, 1e-5, 1e-7])
    data = _core.write_scalar_bundle(
        **scalar.kwargs, u_lim=6.0, ts=1e-3, precision="f32", x_box=box
    )
    info = _core.read_bundle(data)
    assert info["precision"] == "f32"
    assert info["design_id"] != scalar.design_id
    gov = _core.load_bundle(data)
    assert isinstance(gov, _core.GovernorF32)
    h32, g32, _ = gov.rows_f32()
    assert np.array_equal(info["arrays"]["h"], h32.reshape(-1))
    assert set(np.unique(g32)) <= {-1.0, 1.0}
    assert np.all(np.asarray(gov.x_box) >= box.astype(np.float32))


def test_corrupted_bundles_are_refused_with_a_named_error(scalar: deploy.Design) -> None:
    good = scalar.bundle
    rng = np.random.default_rng(1)
    for at in rng.integers(0, len(good), 200):
        bad = bytearray(good)
        bad[at] ^= 0x10
        with pytest.raises(ValueError, match="magic|version|length|CRC"):
            _core.load_bundle(bytes(bad))
    for cut in (0, 10, 59, 60, len(good) // 2, len(good) - 1):
        with pytest.raises(ValueError, match="too short|length"):
            _core.load_bundle(good[:cut])


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_emit_c_compiles_under_c99_pedantic_and_holds_the_bundle(
    scalar: deploy.Design, tmp_path: Path
) -> None:
    h_path, c_path = deploy.emit_c(scalar, tmp_path / "gen")
    main = tmp_path / "main.c"
    main.write_text(
        "#include <stdio.h>\n"
        '#include "refgov_design.h"\n'
        "int main(void) {\n"
        "    size_t i;\n"
        '    printf("%s %d %d %d %lu\\n", REFGOV_DESIGN_ID, REFGOV_DESIGN_KIND, REFGOV_DESIGN_N,\n'
        "           REFGOV_DESIGN_ROWS, (unsigned long)refgov_design_bundle_len);\n"
        "    for (i = 0; i < refgov_design_bundle_len; i++) {\n"
        '        printf("%02x", refgov_design_bundle[i]);\n'
        "    }\n"
        '    printf("\\n");\n'
        "    return 0;\n"
        "}\n"
    )
    exe = tmp_path / "main"
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    subprocess.run(
        ["gcc", *flags, "-I", str(h_path.parent), str(main), str(c_path), "-o", str(exe)],
        check=True,
        capture_output=True,
    )
    # The header alone also compiles as C90.
    subprocess.run(
        [
            "gcc",
            "-std=c90",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-fsyntax-only",
            "-x",
            "c",
            str(h_path),
        ],
        check=True,
        capture_output=True,
    )
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split()
    assert out[:5] == [
        scalar.design_id,
        "1",
        "4",
        str(scalar.info["rows"]),
        str(len(scalar.bundle)),
    ]
    assert bytes.fromhex(out[5]) == scalar.bundle


# ---------------------------------------------------------------------------------------------
# CLI


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_design_inspect_and_outputs(
    scalar: deploy.Design, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_file = tmp_path / "d" / "p2.rgb"
    code, out, err = _run(
        [
            "design",
            "--out",
            str(out_file),
            "--golden",
            str(tmp_path / "p2.gold"),
            "--emit-c",
            str(tmp_path / "c"),
        ],
        capsys,
    )
    assert code == 0, err
    d = deploy.read_design(out_file)
    assert d["design_id"] in out and "Proposed 2" in out and "samples over u_lim" in out
    assert (tmp_path / "c" / "refgov_design.h").exists()
    assert deploy.read_golden(tmp_path / "p2.gold")["design_id"] == d["design_id"]
    # Same parameters, same design ID (the ID names the decisions).
    assert d["design_id"] == scalar.design_id
    code, out, err = _run(["inspect", str(out_file)], capsys)
    assert code == 0, err
    for text in ("scalar governor", d["design_id"], f"{d['crc32c']:08x}", "mass = 14.0", "h "):
        assert text in out, text


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--mass", "-1"], "--mass"),
        (["--pole-hz", "600"], "--pole-hz"),
        (["--u-lim", "0"], "--u-lim"),
        (["--horizon", "0"], "--horizon"),
        (["--kappa", "x"], "--kappa"),
        (["--governor", "pid"], "--governor"),
        (["--max-iter", "5"], "--max-iter"),
        (["--governor", "command", "--max-iter", "0"], "--max-iter"),
        (["--mass", "nope"], "--mass"),
    ],
)
def test_cli_design_bad_flags_one_line_exit_2(
    argv: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run(["design", "--out", str(tmp_path / "x.rgb"), *argv], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x.rgb").exists()


def test_cli_design_needs_out(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["design"], capsys)
    assert code == 2 and "--out" in err and len(err.strip().splitlines()) == 1


def test_cli_inspect_bad_files_one_line_exit_2(
    scalar: deploy.Design, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flipped = bytearray(scalar.bundle)
    flipped[100] ^= 1
    cases = {
        "missing.rgb": None,
        "text.rgb": b"hello, not a bundle\n" * 10,
        "short.rgb": scalar.bundle[:30],
        "cut.rgb": scalar.bundle[:-7],
        "flipped.rgb": bytes(flipped),
        "version.rgb": scalar.bundle[:8] + b"\x09" + scalar.bundle[9:],
    }
    needles = {
        "missing.rgb": "No such file",
        "text.rgb": "magic",
        "short.rgb": "too short",
        "cut.rgb": "length",
        "flipped.rgb": "CRC-32C",
        "version.rgb": "version 9",
    }
    for name, data in cases.items():
        path = tmp_path / name
        if data is not None:
            path.write_bytes(data)
        code, out, err = _run(["inspect", str(path)], capsys)
        assert code == 2, name
        assert out == "" and len(err.strip().splitlines()) == 1, (name, err)
        assert needles[name] in err and name in err, (name, err)
        with pytest.raises((ValueError, OSError)):
            refgov.load_design(path)
