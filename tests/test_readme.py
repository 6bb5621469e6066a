"""The README and docs/ cannot drift from the code: their examples and the README's tour run,
their links and the module names they cite resolve, and the README stays short. The package
docstrings of the sub-packages (their ``__init__.py``) are held to the same names."""

from __future__ import annotations

import ast
import importlib
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
PAGES = [README, *sorted(DOCS.glob("*.md"))]
MAX_README_LINES = 250
# The sections of docs/architecture.md that code cites by name.
ARCHITECTURE_SECTIONS = (
    "Layers", "Data types", "File formats", "Roadmap", "Transitions", "Q*", "The model",
    "Blocked Gibbs", "Posterior summaries", "Prediction in a new world", "SQP planner (arm)",
    "Evaluation", "Registries",
)  # fmt: skip


def _blocks(path: Path, lang: str) -> list[str]:
    """The fenced code blocks of ``path`` opened with ```` ```lang ````, in order."""
    return re.findall(rf"^```{lang}\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def _substituted(block: str, small: dict[str, str], used: set[str]) -> str:
    """``block`` with each ``small`` key replaced by its value; the keys that matched go to
    ``used``."""
    for old, new in small.items():
        if old in block:
            used.add(old)
            block = block.replace(old, new)
    return block


def _run_python_blocks(paths: list[Path], small: dict[str, str], scope: dict) -> None:
    """Every Python block of ``paths``, in order, in ``scope``, scaled down by ``small``; every
    substitution must apply somewhere (else the page changed and the test runs at full size)."""
    used: set[str] = set()
    for path in paths:
        for block in _blocks(path, "python"):
            code = _substituted(block, small, used)
            exec(compile(code, str(path.relative_to(ROOT)), "exec"), scope)
    assert used == set(small), f"substitutions that matched nothing: {set(small) - used}"


def test_readme_is_short() -> None:
    n = len(README.read_text().splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines; keep it to {MAX_README_LINES}"


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    text = heading.strip().lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}


def _links(path: Path) -> list[str]:
    """Targets of the links and images of a page, outside code."""
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    text = re.sub(r"`[^`\n]*`", "", text)
    return re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", text)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_resolve(page: Path) -> None:
    """Every relative link and image points to an existing file (and heading, with #)."""
    bad = []
    for target in _links(page):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {dest.name}")
    assert not bad, f"{page.name}: {bad}"


def test_architecture_has_the_cited_sections() -> None:
    headings = re.findall(r"^## (.+)$", (DOCS / "architecture.md").read_text(), flags=re.M)
    missing = [s for s in ARCHITECTURE_SECTIONS if s not in headings]
    assert not missing, f"docs/architecture.md lacks the sections {missing}"


def _resolves(name: str) -> bool:
    """``cbnirl.a.b.c`` is a module, or an attribute of the longest module prefix."""
    parts = name.split(".")
    for i in range(len(parts), 1, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_module_names_resolve() -> None:
    """Every ``cbnirl.x.y`` the pages name exists (modules and their attributes)."""
    names = set()
    for page in PAGES:
        names |= set(re.findall(r"\bcbnirl(?:\.[A-Za-z_]\w*)+", page.read_text()))
    missing = sorted(n for n in names if not _resolves(n))
    assert not missing, f"names in README.md or docs/ that do not exist: {missing}"


PACKAGES = sorted(
    p
    for top in ("analysis", "inference", "models", "sim")
    for p in (ROOT / top).rglob("__init__.py")
)


@pytest.mark.parametrize("init", PACKAGES, ids=lambda p: str(p.parent.relative_to(ROOT)))
def test_package_docstring_names_resolve(init: Path) -> None:
    """The modules a sub-package's docstring names (``cbnirl.x.y`` and ``:mod:`~.y```) exist."""
    package = "cbnirl." + ".".join(init.parent.relative_to(ROOT).parts)
    doc = ast.get_docstring(ast.parse(init.read_text())) or ""
    names = set(re.findall(r"\bcbnirl(?:\.[A-Za-z_]\w*)+", doc))
    names |= {package + rel for rel in re.findall(r"`~(\.[A-Za-z_][\w.]*)`", doc)}
    missing = sorted(n for n in names if not _resolves(n))
    assert not missing, f"{init.relative_to(ROOT)} names what does not exist: {missing}"


def test_world_example_is_valid() -> None:
    from cbnirl.sim.plane.worlds import world_from_dict

    (block,) = _blocks(DOCS / "file-formats.md", "json")
    world = world_from_dict(json.loads(block), "docs/file-formats.md")
    assert world.kind == "passage" and world.n_walls == 2


def test_readme_python_runs(tmp_path, monkeypatch) -> None:
    """The README's Python blocks, in order, in one namespace, at test size."""
    from cbnirl.sim.plane.roadmap import RoadmapConfig

    monkeypatch.chdir(tmp_path)
    small = {
        "ProblemConfig()": "ProblemConfig(roadmap=RoadmapConfig(n_states=2000))",
        "eta=0.1)": "eta=0.1, chains=1, warmup=5, samples=20)",
    }
    scope: dict = {"RoadmapConfig": RoadmapConfig}
    _run_python_blocks([README], small, scope)
    assert (tmp_path / "runs" / "mine" / "report.html").is_file()
    metrics = scope["metrics"]
    assert isinstance(metrics["reached_goal"], bool) and metrics["dtw"] > 0


@pytest.mark.slow
def test_docs_python_runs(tmp_path, monkeypatch) -> None:
    """The Python blocks of docs/python-api.md and docs/variants.md, at test size."""
    monkeypatch.chdir(tmp_path)
    small = {
        "n_states=5000, seed=0": "n_states=2000, seed=0",
        "ProblemConfig()": "ProblemConfig(roadmap=RoadmapConfig(n_states=2000))",
        "chains=4))": "chains=1, warmup=5, samples=20))",
        "FitConfig(chains=2)": "FitConfig(chains=2, warmup=5, samples=20)",
        "num_warmup=500,": "num_warmup=5,",
        "num_samples=3000,": "num_samples=20,",
        "num_chains=4,": "num_chains=2,",
        "MaxEntConfig(seed=0)": "MaxEntConfig(seed=0, iterations=20)",
        '"cbnirl-py05"': '"cbnirl-py05-docs"',
    }
    scope: dict = {}
    _run_python_blocks([DOCS / "python-api.md", DOCS / "variants.md"], small, scope)
    assert scope["qt"].q_obs.ndim == 4 and scope["z"].shape[:2] == (2, 20)
    assert (tmp_path / "runs" / "semicircle" / "report.html").is_file()
    from cbnirl.models.variants import get_variant

    assert get_variant("cbnirl-py05-docs").discount == 0.5


def _shell_commands(path: Path) -> list[list[str]]:
    """The ``cbnirl`` commands of a page's ``sh`` blocks, as argv lists (``make`` lines are
    setup, not run); any other line fails the test."""
    commands = []
    for block in _blocks(path, "sh"):
        for line in block.replace("\\\n", " ").splitlines():
            argv = shlex.split(line, comments=True)
            if not argv or argv[0] == "make":
                continue
            assert argv[0] == "cbnirl", f"{path.name}: an sh block runs {line!r}"
            commands.append(argv[1:])
    return commands


SH_PAGES = [p for p in PAGES if _blocks(p, "sh")]


@pytest.mark.parametrize("page", SH_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_shell_blocks_hold_only_commands(page: Path) -> None:
    """``sh`` blocks hold ``make`` and ``cbnirl`` lines only (``text`` blocks hold synopses), so
    :func:`test_tour_runs` runs every command a reader is told to type."""
    assert _shell_commands(page) or page != README


# Options that shrink each tour command to test size (argparse keeps the last of a repeated
# option). A command of the tour not listed here fails the test: give it a size first.
TOUR_SIZES = {
    ("world", "show"): ["--n-states", "2000", "--no-progress"],
    ("fit",): ["--n-states", "2000", "--chains", "2", "--warmup", "20", "--samples", "100",
               "--no-progress"],
    ("report",): [],
    ("predict",): ["--no-progress"],
    ("arm", "fit"): ["--n-states", "2000", "--chains", "1", "--warmup", "20", "--samples", "100",
                     "--tempering", "none", "--no-progress"],
    ("arm", "plan"): ["--initial-poses", "1", "--no-progress"],
}  # fmt: skip


PLUGIN = "my_variants.py"  # the README's plugin file, which its tour fits with --variants


def readme_plugin() -> str:
    """The README's Python block that opens with ``# my_variants.py``."""
    (block,) = [b for b in _blocks(README, "python") if b.startswith(f"# {PLUGIN}")]
    return block


def _cbnirl() -> str | None:
    beside = Path(sys.executable).with_name("cbnirl")
    return str(beside) if beside.exists() else shutil.which("cbnirl")


@pytest.mark.slow
def test_tour_runs(tmp_path: Path) -> None:
    """The README's tour, command by command, in a fresh folder, at test size."""
    exe = _cbnirl()
    if exe is None:
        pytest.skip("the cbnirl entry point is not installed")
    (tmp_path / PLUGIN).write_text(readme_plugin())
    outputs = []
    for argv in _shell_commands(README):
        key = tuple(argv[:2]) if argv[0] in ("world", "arm") else (argv[0],)
        assert key in TOUR_SIZES, f"the tour runs `cbnirl {' '.join(key)}`: add it to TOUR_SIZES"
        cmd = [exe, *argv, *TOUR_SIZES[key]]
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, f"{shlex.join(cmd)}:\n{proc.stderr[-3000:]}"
        outputs.append((key, proc.stdout))
    assert (tmp_path / "runs" / "passage" / "report.html").is_file()
    late = json.loads((tmp_path / "runs" / "late" / "config.json").read_text())
    assert late["kernel"] == "generic" and late["variant_files"][0]["path"].endswith(PLUGIN)
    last = {key: out.strip().splitlines()[-1] for key, out in outputs}
    assert "reached_goal" in json.loads(last[("predict",)])
    assert json.loads(last[("arm", "plan")])["n"] == 1
