"""The robustness sweep: any Executor, ordered results, kappa table, figures (quick grid)."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing

import pytest

from refgov.robustness import Case, default_cases, kappa_table, plot, run_case, sweep


class CountingExecutor(cf.ThreadPoolExecutor):
    """A stand-in for a distributed engine's Executor."""

    def __init__(self) -> None:
        super().__init__(max_workers=2)
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


@pytest.fixture(scope="module")
def quick_results():
    cases = default_cases(quick=True)
    with CountingExecutor() as ex:
        results = sweep(cases, executor=ex, progress=False)
        assert ex.submitted == len(cases)
    return cases, results


def test_results_come_back_in_case_order(quick_results):
    cases, results = quick_results
    assert len(results) == len(cases)
    for c, r in zip(cases, results, strict=True):
        assert (r["sweep"], r["value"]) == (c.sweep, c.value)


def test_the_governor_never_exceeds_the_limit_under_mass_mismatch(quick_results):
    _, results = quick_results
    p2 = [r for r in results if r["sweep"] == "mass" and r["method"] == "proposed2"]
    assert len(p2) == 6
    for r in p2:
        assert r["samples_above_limit"] == 0
        assert r["max_abs_u_over_limit"] <= 1 + 1e-9
        assert r["settling_s"] is not None
    p1 = [r for r in results if r["sweep"] == "mass" and r["method"] == "proposed1"]
    assert all(r["max_abs_u_over_limit"] > 5 for r in p1)


def test_kappa_table_reports_each_impulse(quick_results):
    _, results = quick_results
    table = kappa_table(results)
    assert [t["impulse"] for t in table] == [25.0, 100.0, 400.0]
    for t in table:
        assert t["kappa_gilbert_tan"] > 50
        assert set(t["settling_by_kappa"]) == {0, 6, 75}
        if t["kappa_needed"] is not None:
            assert t["rows_needed"] == 2 * (t["kappa_needed"] + 1)
    # 25 N never empties the set: any depth settles alike.
    assert table[0]["kappa_needed"] == 0


def test_default_process_pool_and_progress(capsys):
    cases = [Case("beta", 10.0), Case("horizon", 3.0, horizon=3)]
    results = sweep(cases)
    assert results[0]["settling_s"] == results[1]["settling_s"]
    assert "2/2" in capsys.readouterr().err


def test_dask_cluster_gives_the_process_pool_results():
    """Two local Dask workers (processes), through the Client itself and its executor."""
    distributed = pytest.importorskip("distributed")
    cases = [
        Case("beta", 10.0),
        Case("horizon", 5.0, horizon=5),
        Case("impulse", 200.0, impulse=200.0),
    ]
    local = sweep(cases, progress=False)
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    with cluster, distributed.Client(cluster) as client:
        on_client = sweep(cases, executor=client, progress=False)
        on_executor = sweep(cases, executor=client.get_executor(), progress=False)
        assert len(client.scheduler_info()["workers"]) == 2
    assert on_client == local and on_executor == local


class MapOnly:
    """A pool that has only ``map`` (no ``imap``, no ``submit``), e.g. a custom cluster pool."""

    def __init__(self, pool) -> None:
        self.pool = pool
        self.calls = 0

    def map(self, fn, iterable):
        self.calls += 1
        return self.pool.map(fn, iterable)


def test_multiprocessing_pool_gives_the_process_pool_results(capsys):
    """A multiprocessing.Pool-like object (what Ray's ray.util.multiprocessing.Pool is): through
    its imap, or its map when it has nothing else; the caller's pool stays open."""
    cases = [Case("beta", 10.0), Case("horizon", 5.0, horizon=5)]
    local = sweep(cases, progress=False)
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        on_pool = sweep(cases, executor=pool)
        assert "2/2" in capsys.readouterr().err
        map_only = MapOnly(pool)
        on_map = sweep(cases, executor=map_only, progress=False)
        assert map_only.calls == 1
        assert pool.apply(len, ([1, 2],)) == 2  # still open
    assert on_pool == local and on_map == local


def test_an_executor_of_the_wrong_kind_is_refused():
    with pytest.raises(TypeError, match="executor: expected"):
        sweep([Case("beta", 10.0)], executor=object(), progress=False)


def test_run_case_with_a_fixed_depth():
    r = run_case(Case("impulse_kappa", 100.0, kappa=12))
    assert r["kappa"] == 12 and r["rows"] == 26


def test_plots_are_written(quick_results, tmp_path):
    _, results = quick_results
    paths = plot(results, tmp_path)
    assert len(paths) == 3
    for p in paths:
        assert p.stat().st_size > 10_000
