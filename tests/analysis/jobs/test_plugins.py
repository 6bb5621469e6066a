"""Variant plugin files: imported once per process and content, all or nothing, errors naming
the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from cbnirl.analysis.errors import UsageError
from cbnirl.analysis.jobs.plugins import load_variant_files, variant_file_records
from cbnirl.analysis.store.io import file_sha256
from cbnirl.models.variants import REGISTRY


@pytest.fixture(autouse=True)
def _registry():
    """Each test's registrations leave with it."""
    before = dict(REGISTRY)
    yield
    REGISTRY.clear()
    REGISTRY.update(before)


def _plugin(folder: Path, name: str, discount: float = 0.5, extra: str = "") -> Path:
    path = folder / f"{name.replace('-', '_')}.py"
    path.write_text(
        "from cbnirl.models import Variant, register_variant\n"
        f"register_variant(Variant({name!r}, 'all', {discount}), replace=True)\n{extra}"
    )
    return path


def test_a_file_loaded_twice_registers_once(tmp_path: Path) -> None:
    path = _plugin(tmp_path, "plug-twice")
    assert load_variant_files([path]) == ["plug-twice"]
    first = REGISTRY["plug-twice"]
    # The second load neither re-imports the file nor replaces its variant.
    assert load_variant_files([str(path), path]) == ["plug-twice"]
    assert REGISTRY["plug-twice"] is first


def test_a_changed_file_is_imported_again(tmp_path: Path) -> None:
    path = _plugin(tmp_path, "plug-edit", discount=0.5)
    load_variant_files([path])
    _plugin(tmp_path, "plug-edit", discount=0.25)
    assert load_variant_files([path]) == ["plug-edit"]
    assert REGISTRY["plug-edit"].discount == 0.25


def test_a_file_that_fails_half_way_registers_nothing(tmp_path: Path) -> None:
    path = _plugin(tmp_path, "plug-half", extra="raise KeyError('no such thing')\n")
    with pytest.raises(UsageError, match="KeyError: 'no such thing'") as info:
        load_variant_files([path])
    assert str(path) in str(info.value)
    assert "plug-half" not in REGISTRY


def test_several_files_give_all_their_names(tmp_path: Path) -> None:
    a, b = _plugin(tmp_path, "plug-a"), _plugin(tmp_path, "plug-b")
    assert load_variant_files([a, b]) == ["plug-a", "plug-b"]
    assert {"plug-a", "plug-b"} <= set(REGISTRY)


def test_records_hold_each_file_once_with_its_hash(tmp_path: Path) -> None:
    path = _plugin(tmp_path, "plug-record")
    records = variant_file_records([path, tmp_path / ".." / tmp_path.name / path.name])
    assert records == [{"path": str(path.resolve()), "sha256": file_sha256(path)}]
