"""posterior.nc: compressed on disk, read back to the same numbers."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

from cbnirl.analysis.jobs.fit import fit_world
from cbnirl.analysis.store.run import COMPRESSION, load_run, netcdf_encoding, run_tree, save_run
from cbnirl.inference.problem import ProblemConfig
from cbnirl.inference.sampler.fit import FitConfig
from cbnirl.sim.plane.builtins import sinusoid
from cbnirl.sim.plane.roadmap import RoadmapConfig


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    problem = ProblemConfig(roadmap=RoadmapConfig(n_states=800, seed=0))
    run = fit_world(sinusoid(), None, problem, FitConfig(chains=2, warmup=20, samples=60), False)
    return run, save_run(run, tmp_path_factory.mktemp("runs") / "run")


def _variables(tree: xr.DataTree):
    for node in tree.subtree:
        for name, var in node.data_vars.items():
            yield node.path, name, var


def _undated(tree: xr.DataTree) -> xr.DataTree:
    """``tree`` without the ``created_at`` stamps (each call of :func:`run_tree` has its own)."""
    tree = tree.copy()
    for node in tree.subtree:
        node.attrs.pop("created_at", None)
    return tree


def test_posterior_file_reads_back_exactly(saved) -> None:
    run, out = saved
    want = run_tree(run)
    got = xr.open_datatree(out / "posterior.nc", engine="h5netcdf").load()
    assert _undated(got).identical(_undated(want))
    pairs = zip(_variables(want), _variables(got), strict=True)
    for (path, name, a), (path_b, name_b, b) in pairs:
        assert (path, name) == (path_b, name_b)
        assert a.dtype == b.dtype, (path, name)
        np.testing.assert_array_equal(a.values, b.values)
    again, _ = load_run(out)
    for name, draws in run.result.samples.items():
        np.testing.assert_array_equal(again.result.samples[name], draws)
    np.testing.assert_array_equal(again.result.log_joint, run.result.log_joint)


def test_every_data_variable_is_compressed(saved, tmp_path: Path) -> None:
    run, out = saved
    tree = run_tree(run)
    expected = {f"{path.rstrip('/')}/{name}" for path, name, v in _variables(tree) if v.ndim}
    assert expected, "the tree has data variables"
    with h5py.File(out / "posterior.nc", "r") as f:
        for key in expected:
            ds = f[key]
            assert ds.compression == "gzip", key
            assert ds.compression_opts == COMPRESSION["complevel"], key
            assert ds.shuffle, key
    tree.to_netcdf(tmp_path / "plain.nc", engine="h5netcdf")
    assert (out / "posterior.nc").stat().st_size < (tmp_path / "plain.nc").stat().st_size


def test_encoding_skips_scalars_and_strings() -> None:
    tree = xr.DataTree.from_dict(
        {
            "/": xr.Dataset({"x": ("t", np.arange(4)), "s": ("t", list("abcd")), "k": 3.0}),
            "/child": xr.Dataset({"y": (("a", "b"), np.zeros((2, 3), np.float32))}),
        }
    )
    assert netcdf_encoding(tree) == {"/": {"x": COMPRESSION}, "/child": {"y": COMPRESSION}}


def test_an_uncompressed_posterior_still_loads(saved, tmp_path: Path) -> None:
    run, out = saved
    plain = tmp_path / "plain"
    plain.mkdir()
    for name in ("config.json", "mode.json", "metrics.json"):
        (plain / name).write_bytes((out / name).read_bytes())
    run_tree(run).to_netcdf(plain / "posterior.nc", engine="h5netcdf")
    again, _ = load_run(plain)
    np.testing.assert_array_equal(again.result.samples["z"], run.result.samples["z"])
