"""``--kernel`` and ``--variants FILE.py`` of ``cbnirl fit`` and ``cbnirl arm fit``: the kernel
that ran in config.json and the report, plugin variants by name, bad plugins exit 2."""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path

import pytest

from cbnirl.analysis.cli.main import build_parser, main
from cbnirl.analysis.store.io import file_sha256
from cbnirl.analysis.store.run import load_run

ROOT = Path(__file__).resolve().parents[3]
TINY = ["--n-states", "900", "--chains", "1", "--warmup", "5", "--samples", "10", "--no-progress"]
FIT = ["fit", "--world", "sinusoid", *TINY]
ARM_FIT = ["arm", "fit", "--tempering", "none", "--no-progress"]  # refused before any fitting
OWN_MODEL = """\
from cbnirl.models import Variant, register_variant


def my_model(data, hyper):
    pass


register_variant(Variant({name!r}, "none", model=my_model))
"""


def _readme_plugin() -> tuple[str, list[str]]:
    """The README's plugin file and the ``cbnirl fit`` command that loads it."""
    text = (ROOT / "README.md").read_text()
    (block,) = re.findall(r"^```python\n(# my_variants\.py.*?)^```", text, flags=re.S | re.M)
    (line,) = [ln for ln in text.splitlines() if ln.startswith("cbnirl fit") and "--variants" in ln]
    return block, shlex.split(line)[1:]


@pytest.fixture(scope="module")
def generic_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("generic") / "run"
    assert main([*FIT, "--kernel", "generic", "--seed", "1", "--out", str(out)]) == 0
    return out


def test_kernel_generic_runs_and_is_recorded(generic_run: Path) -> None:
    config = json.loads((generic_run / "config.json").read_text())
    assert config["kernel"] == "generic" and config["fit"]["kernel"] == "generic"
    assert "variant_files" not in config
    run, _ = load_run(generic_run)
    assert run.result.kernel == "generic"
    assert "<td>kernel</td><td>generic</td>" in (generic_run / "report.html").read_text()


def test_a_run_whose_config_names_no_kernel_loads_as_fast(generic_run: Path, tmp_path: Path):
    run, tree = load_run(generic_run)
    config = {k: v for k, v in run.config.items() if k != "kernel"}
    config["fit"] = {k: v for k, v in config["fit"].items() if k != "kernel"}
    old = tmp_path / "old"
    shutil.copytree(generic_run, old, ignore=shutil.ignore_patterns("posterior.nc"))
    tree.attrs["config"] = json.dumps(config)
    tree.to_netcdf(old / "posterior.nc", engine="h5netcdf")
    assert load_run(old)[0].result.kernel == "fast"
    assert main(["report", str(old)]) == 0
    assert "<td>kernel</td><td>fast (auto)</td>" in (old / "report.html").read_text()


def test_the_readme_plugin_fits_and_is_recorded(tmp_path: Path, monkeypatch, capsys) -> None:
    block, argv = _readme_plugin()
    method = argv[argv.index("--method") + 1]
    # Another test may have run the README's blocks in this process: a name of its own.
    name = f"{method}-{tmp_path.name}"
    plugin = tmp_path / argv[argv.index("--variants") + 1]
    plugin.write_text(block.replace(f'"{method}"', f'"{name}"'))
    argv[argv.index("--method") + 1] = name
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--world", "semicircle", *TINY]) == 0
    out = tmp_path / argv[argv.index("--out") + 1]
    config = json.loads((out / "config.json").read_text())
    assert config["variant_files"] == [
        {"path": str(plugin.resolve()), "sha256": file_sha256(plugin)}
    ]
    assert config["fit"]["method"] == name and config["kernel"] == "generic"
    assert re.search(r"kernel\s*│\s*generic \(auto\)", capsys.readouterr().out)


@pytest.mark.parametrize("command", [FIT, ARM_FIT], ids=["fit", "arm-fit"])
def test_kernel_fast_on_a_model_without_one_exits_2(command, tmp_path: Path, capsys) -> None:
    name = f"own-model-{tmp_path.name}"
    plugin = tmp_path / "own.py"
    plugin.write_text(OWN_MODEL.format(name=name))
    out = tmp_path / "run"
    args = ["--variants", str(plugin), "--method", name, "--kernel", "fast", "--out", str(out)]
    assert main([*command, *args]) == 2
    err = capsys.readouterr().err
    assert "'my_model' has no fast kernel" in err and "Traceback" not in err
    assert not out.exists()


def test_unknown_method_names_the_plugin_variants(tmp_path: Path, capsys) -> None:
    name = f"own-model-{tmp_path.name}"
    plugin = tmp_path / "own.py"
    plugin.write_text(OWN_MODEL.format(name=name))
    out = tmp_path / "run"
    assert main([*FIT, "--variants", str(plugin), "--method", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown variant 'nope'" in err and name in err and "cbnirl-subsets" in err


BAD_PLUGINS = {
    "missing": ("gone.py", None, "no such file"),
    "not-python": ("variants.txt", "x = 1\n", "expected a Python file"),
    "raises": ("boom.py", "raise RuntimeError('boom at import')\n", "RuntimeError: boom at import"),
    "syntax": ("broken.py", "def f(:\n", "SyntaxError"),
    "registers-nothing": ("empty.py", "x = 1\n", "registers no variant"),
}


@pytest.mark.parametrize("command", [FIT, ARM_FIT], ids=["fit", "arm-fit"])
@pytest.mark.parametrize("case", sorted(BAD_PLUGINS))
def test_bad_variants_file_exits_2_naming_it(command, case, tmp_path: Path, capsys) -> None:
    filename, text, needle = BAD_PLUGINS[case]
    plugin = tmp_path / filename
    if text is not None:
        plugin.write_text(text)
    out = tmp_path / "run"
    assert main([*command, "--variants", str(plugin), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--variants {plugin}:" in err and needle in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("cmd", [["fit", "--world", "semicircle"], ["arm", "fit"]])
def test_both_fit_commands_take_kernel_and_repeated_variants(cmd: list[str], capsys) -> None:
    parser = build_parser()
    args = parser.parse_args([*cmd, "--out", "r"])
    assert args.kernel == "auto" and args.variants is None
    extra = ["--kernel", "generic", "--variants", "a.py", "--variants", "b.py"]
    args = parser.parse_args([*cmd, *extra, "--out", "r"])
    assert args.kernel == "generic" and [p.name for p in args.variants] == ["a.py", "b.py"]
    with pytest.raises(SystemExit) as info:
        parser.parse_args([*cmd, "--kernel", "slow", "--out", "r"])
    assert info.value.code == 2 and "invalid choice: 'slow'" in capsys.readouterr().err
