"""Every benchmark script runs end to end with tiny arguments, writing only under ``tmp_path``.

The scripts are hand-run (``make bench``), so nothing else notices when a change of the library
breaks one. Each is loaded from its path and its ``main(argv)`` called as the command line would
call it; the JSON it writes must name the benchmark's quantities. The heavier ones (JIT
compilation of several kernels or of tslearn, SQP plans, arm fits) are marked slow.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ROOT / "benchmarks"
RESULTS = BENCHMARKS / "results"
SCRIPTS = (
    "bench_qstar", "bench_gibbs", "bench_predict", "bench_arm", "bench_sqp",
    "bench_roadmap_cache", "bench_sweep_threads", "table1_cost",
)  # fmt: skip


def _load(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module (its folder on the path, as when it is run)."""
    saved = list(sys.path)
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(
            f"cbnirl_bench_{name}", BENCHMARKS / f"{name}.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = saved
    return module


@pytest.fixture(autouse=True)
def results_untouched() -> Iterator[None]:
    """No smoke run writes into benchmarks/results (the recorded numbers)."""
    before = {p: p.stat().st_mtime_ns for p in RESULTS.glob("*")}
    yield
    after = {p: p.stat().st_mtime_ns for p in RESULTS.glob("*")}
    assert after == before, "a smoke run wrote into benchmarks/results"


def _run(name: str, args: list[str], out: Path, monkeypatch: pytest.MonkeyPatch) -> dict:
    monkeypatch.chdir(ROOT)  # the default output paths are relative to the repository root
    assert _load(name).main([*args, "--out", str(out)]) == 0
    return json.loads(out.read_text())


def test_every_script_has_a_smoke_test() -> None:
    found = {p.stem for p in BENCHMARKS.glob("*.py")} - {"reference_gibbs", "numpy_vi"}
    assert found == set(SCRIPTS)
    text = Path(__file__).read_text()
    assert all(f'_run("{name}"' in text for name in SCRIPTS)


def test_bench_qstar(tmp_path: Path, monkeypatch) -> None:
    args = ["--repeats", "1", "--numpy-solves", "1", "--n-states", "800", "--grid-size", "2"]
    res = _run("bench_qstar", args, tmp_path / "q.json", monkeypatch)
    assert [r["solver"] for r in res["rows"]][:3] == ["bfs", "vi", "vi"]
    assert all(r["max_abs_diff_vs_cbnirl"] < 1e-4 for r in res["rows"][3:])


def test_reference_kernel_takes_the_kernel_arguments() -> None:
    """What fit() passes to BlockedGibbs, the reference kernel accepts (bench_gibbs swaps it in);
    the slow bench_gibbs smoke run fits with it."""
    import inspect

    from cbnirl.inference.sampler.kernel import BlockedGibbs

    reference = _load("reference_gibbs").ReferenceBlockedGibbs
    ours = inspect.signature(BlockedGibbs).parameters
    theirs = inspect.signature(reference).parameters
    assert list(theirs) == list(ours)
    assert all(theirs[k].default == ours[k].default for k in ours)
    reference(None, anneal=None, betas=None, split_merge=0, split_merge_replicas=None)
    with pytest.raises(ValueError, match="no tempering or split-merge"):
        reference(None, split_merge=1)


def test_bench_gibbs_command_line_and_distance(tmp_path: Path) -> None:
    """The command-line fit bench_gibbs times is the issue's command; the distance is TV."""
    bench = _load("bench_gibbs")
    cmd = bench._cli_fit_command("generic", tmp_path / "run", ["--chains", "1"])
    assert Path(cmd[0]).name == "cbnirl"
    assert cmd[1:] == ["fit", "--world", "semicircle", "--kernel", "generic",
                       "--out", str(tmp_path / "run"), "--force", "--chains", "1"]  # fmt: skip
    assert bench._total_variation({"1": 0.25, "2": 0.75}, {"2": 0.5, "3": 0.5}) == 0.5
    assert bench._total_variation({"2": 1.0}, {"2": 1.0}) == 0.0
    assert bench._count_distribution([[2, 2, 3], [1, 2, 2]]) == {"1": 1 / 6, "2": 4 / 6, "3": 1 / 6}


@pytest.mark.slow
def test_bench_gibbs(tmp_path: Path, monkeypatch) -> None:
    """Every part at tiny sizes, the generic kernel's included: (a) with and without split-merge,
    (b)'s fits and command-line fits, (d) and the targets."""
    args = ["--repeats", "1", "--sweeps", "5", "--settings", "1-vectorized", "--kernels", "cbnirl",
            "generic", "--fit-repeats", "1", "--n-states", "800", "--fit-chains", "1",
            "--fit-warmup", "5", "--fit-samples", "10"]  # fmt: skip
    res = _run("bench_gibbs", args, tmp_path / "g.json", monkeypatch)
    assert {r["kernel"] for r in res["sampling"]} == {"reference", "cbnirl", "generic"}
    assert set(res["whole_fit"]) == {"reference", "cbnirl", "generic"}
    assert {k: f["fit_kernel"] for k, f in res["whole_fit"].items()} == {
        "reference": "fast", "cbnirl": "fast", "generic": "generic"
    }  # fmt: skip
    cli = res["command_line_fit"]["fits"]
    assert {k: f["fit_kernel"] for k, f in cli.items()} == {"cbnirl": "fast", "generic": "generic"}
    # same problem, seed and sizes: the command line samples what fit() in (b) samples
    assert all(cli[k]["count_distribution"] == res["whole_fit"][k]["count_distribution"]
               for k in cli)  # fmt: skip
    post = res["same_posterior"]
    assert post["draws"] == [1, 10]
    dists = post["count_distribution"]
    assert all(abs(sum(d.values()) - 1) < 1e-9 for d in dists.values())
    tv = 0.5 * sum(abs(dists["cbnirl"].get(k, 0) - dists["generic"].get(k, 0))
                   for k in set(dists["cbnirl"]) | set(dists["generic"]))  # fmt: skip
    assert post["total_variation"] == pytest.approx(tv)
    targets = {t["target"]: t for t in res["targets"]}
    assert len(targets) == 3 and not any(t["at_issue_size"] for t in targets.values())
    fit_target = next(t for name, t in targets.items() if "cbnirl fit" in name)
    assert fit_target["generic"] == cli["generic"]["process_seconds"]


@pytest.mark.slow
def test_bench_predict(tmp_path: Path, monkeypatch) -> None:
    args = ["--passages", "1", "--n-states", "300", "--warmup-states", "300"]
    res = _run("bench_predict", args, tmp_path / "p.json", monkeypatch)
    assert len(res["rows"]) == 1 and res["rows"][0]["same_path"] and res["rows"][0]["dtw_agree"]


@pytest.mark.slow
def test_bench_arm(tmp_path: Path, monkeypatch) -> None:
    res = _run("bench_arm", ["--quick"], tmp_path / "a.json", monkeypatch)
    assert {"collision", "roadmap", "kinematics", "ik", "fit"} <= set(res)


@pytest.mark.slow
def test_bench_sqp(tmp_path: Path, monkeypatch) -> None:
    res = _run("bench_sqp", ["--starts", "1"], tmp_path / "s.json", monkeypatch)
    assert res["config"]["starts"] == 1


@pytest.mark.slow
def test_bench_roadmap_cache(tmp_path: Path, monkeypatch) -> None:
    args = ["--poses", "1", "--pipes", "straight", "--n-states", "300"]
    res = _run("bench_roadmap_cache", args, tmp_path / "r.json", monkeypatch)
    assert res["all_same"]


@pytest.mark.slow
def test_bench_sweep_threads(tmp_path: Path, monkeypatch) -> None:
    args = ["--poses", "1", "--pipes", "straight", "--chunks", "1", "--workers", "1",
            "--repeats", "1"]  # fmt: skip
    res = _run("bench_sweep_threads", args, tmp_path / "t.json", monkeypatch)
    assert res["tasks"] == 1


@pytest.mark.slow
def test_table1_cost(tmp_path: Path, monkeypatch) -> None:
    """On a real one-task plan sweep of Table 1's kind (TO+Human, one pose)."""
    from cbnirl.analysis.jobs.arm_plan import TASK_FN
    from cbnirl.analysis.jobs.sweep import Task, run_sweep

    kwargs = {"run_dir": None, "method": "human", "n_states": None, "digest": None,
              "n_poses": 1, "seed": 0, "pipe": "straight", "pose_indices": [0]}  # fmt: skip
    plans = tmp_path / "plans"
    task = Task("straight_human_poses=000-000", TASK_FN, kwargs)
    assert run_sweep([task], plans, workers=1, progress=False).done == 1
    res = _run("table1_cost", ["--plans", str(plans)], tmp_path / "c.json", monkeypatch)
    assert res["tasks"] == 1 and res["rows"]["human"]["poses"] == 1
