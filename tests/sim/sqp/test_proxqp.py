"""The planner's proxsuite build: the same QP gives the same solution, bit for bit."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from cbnirl.sim.sqp.proxqp import is_plain_build
from cbnirl.sim.sqp.qp import QPData, QPSolver


def _random_qp(rng: np.random.Generator, n: int = 158, m: int = 125) -> QPData:
    # The size of the benchmark leg's QP (L = 20), where the vectorised builds' solutions differ.
    a = rng.normal(size=(n, n))
    c = rng.normal(size=(m, n))
    return QPData(
        H=a @ a.T + np.eye(n), g=rng.normal(size=n), C=c, l=np.full(m, -1e20),
        u=rng.uniform(0.1, 1.0, m), lb=-np.ones(n), ub=np.ones(n),
    )  # fmt: skip


def test_fresh_solvers_return_identical_solutions() -> None:
    assert is_plain_build()
    data = _random_qp(np.random.default_rng(11))
    solutions = [QPSolver(1e-8).solve(data, same_rows=False) for _ in range(20)]
    assert solutions[0] is not None
    for x in solutions[1:]:
        np.testing.assert_array_equal(x, solutions[0])


def test_a_qp_stopped_by_its_iteration_caps_counts_as_failed() -> None:
    # The caps bound a QP's work at about max_iter * max_iter_in inner iterations
    # (SQPConfig.qp_max_iter, qp_max_iter_in): a QP that needs more gives None (the SQP then
    # shrinks its box) rather than running for minutes.
    data = _random_qp(np.random.default_rng(12))
    full = QPSolver(1e-8)
    assert full.solve(data, same_rows=False) is not None
    need = full.qp.results.info
    assert need.iter_ext > 3 and need.iter > 2 * need.iter_ext
    assert QPSolver(1e-8, max_iter=need.iter_ext - 1).solve(data, same_rows=False) is None
    # The inner cap alone moves work to outer iterations, each bounded.
    inner = QPSolver(1e-8, max_iter_in=1)
    assert inner.solve(data, same_rows=False) is not None
    assert inner.qp.results.info.iter <= 2 * inner.qp.results.info.iter_ext
    capped = QPSolver(1e-8, max_iter=3, max_iter_in=2)
    assert capped.solve(data, same_rows=False) is None
    assert capped.qp.results.info.iter <= 3 * 2


def test_a_later_import_of_proxsuite_gets_the_same_build() -> None:
    # In a fresh process: the planner first, then proxsuite and qpsolvers (which would load a
    # second, clashing build if the first were not registered as `proxsuite`).
    code = (
        "from cbnirl.sim.sqp.proxqp import is_plain_build, proxsuite as planner\n"
        "import numpy as np, proxsuite, qpsolvers\n"
        "assert proxsuite is planner and is_plain_build()\n"
        "x = qpsolvers.solve_qp(np.eye(2), np.ones(2), solver='proxqp')\n"
        "assert np.allclose(x, -1.0, atol=1e-5), x\n"
    )
    run = _in_fresh_process(code)
    assert run.returncode == 0, run.stderr[-2000:]


def _in_fresh_process(code: str, **env: str) -> subprocess.CompletedProcess:
    import os

    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
        env={**os.environ, **env},
    )  # fmt: skip


def test_the_build_is_chosen_by_name_and_a_bad_name_is_refused() -> None:
    code = "from cbnirl.sim.sqp.proxqp import is_plain_build; print(is_plain_build())"
    fast = _in_fresh_process(code, CBNIRL_PROXSUITE_BUILD="vectorised")
    assert fast.returncode == 0 and fast.stdout.strip() == "False", fast.stderr[-2000:]
    bad = _in_fresh_process(code, CBNIRL_PROXSUITE_BUILD="avx9")
    assert bad.returncode != 0
    assert "CBNIRL_PROXSUITE_BUILD" in bad.stderr and "avx9" in bad.stderr


def test_result_files_record_the_build_by_the_same_variable() -> None:
    from cbnirl.analysis.store.provenance import PROXSUITE_BUILD_VARIABLE, provenance
    from cbnirl.sim.sqp.proxqp import BUILD_VARIABLE

    assert PROXSUITE_BUILD_VARIABLE == BUILD_VARIABLE
    record = provenance({}, 0)
    assert record["proxsuite_build"] in ("plain", "vectorised")
    assert record["versions"]["proxsuite"] is not None


@pytest.mark.parametrize(
    ("code", "env", "expected"),
    [
        ("", {"CBNIRL_PROXSUITE_BUILD": "plain"}, "plain False"),
        ("", {"CBNIRL_PROXSUITE_BUILD": "vectorised"}, "vectorised False"),
        ("import cbnirl.sim.sqp.proxqp", {"CBNIRL_PROXSUITE_BUILD": "plain"}, "plain True"),
        (
            "import proxsuite; import cbnirl.sim.sqp.proxqp",
            {"CBNIRL_PROXSUITE_BUILD": "plain"},
            "vectorised True",
        ),
    ],
    ids=["nothing-loaded", "asked-vectorised", "planner-loaded", "proxsuite-first"],
)
def test_result_files_record_the_build_that_runs(code: str, env: dict, expected: str) -> None:
    """Where proxsuite is loaded, the build loaded (a user's own ``import proxsuite`` before the
    planner's gives the vectorised one); else the one the planner would load, nothing loaded."""
    show = (
        "from cbnirl.analysis.store.provenance import provenance; import sys; "
        "r = provenance({}, 0); "
        "print(r['proxsuite_build'], r['proxsuite_loaded'], 'proxsuite' in sys.modules)"
    )
    proc = _in_fresh_process(f"{code}\n{show}" if code else show, **env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    build, loaded, present = proc.stdout.split()
    assert f"{build} {loaded}" == expected and present == loaded


def test_provenance_names_the_plain_build_as_proxqp_does() -> None:
    from cbnirl.analysis.store.provenance import PLAIN_BUILD_MODULE
    from cbnirl.sim.sqp.proxqp import PLAIN_BUILD

    assert PLAIN_BUILD_MODULE == PLAIN_BUILD
