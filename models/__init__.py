"""cbnirl.models: the model as pure array math, with no worlds, files or samplers
(docs/architecture.md, "Layers").

:mod:`~.problem` (the :class:`~.problem.Problem` container), :mod:`~.mdp` (constraint masks and
the truncated transitions of eq. 2), :mod:`~.value_iteration` and :mod:`~.qtables` (Q* of every
constraint and subgoal), :mod:`~.constraints` (candidate features, the grid F), :mod:`~.layout`
(which Q-table row is which constraint), :mod:`~.partitions` (the truncated CRP / Pitman-Yor
prior), :mod:`~.model` (the NumPyro model), :mod:`~.variants` (the registry of model variants)
and :mod:`~.maxent` (MaxEnt IRL's passes).

What a variant plugin imports is importable from here: :class:`~.variants.Variant`,
:func:`~.variants.register_variant`, :class:`~.partitions.TruncatedPartition`,
:class:`~.model.ModelData` and :class:`~.model.Hyper`, loaded on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cbnirl.models.model import Hyper, ModelData
    from cbnirl.models.partitions import TruncatedPartition
    from cbnirl.models.variants import Variant, register_variant

# What a variant plugin needs (docs/variants.md), by the module that defines it. Imported on
# first use: every ``cbnirl.models.X`` import runs this file, and most (the errors, the layout)
# must not pull in JAX and NumPyro.
_PUBLIC = {
    "Variant": "cbnirl.models.variants",
    "register_variant": "cbnirl.models.variants",
    "TruncatedPartition": "cbnirl.models.partitions",
    "ModelData": "cbnirl.models.model",
    "Hyper": "cbnirl.models.model",
}
__all__ = ["Hyper", "ModelData", "TruncatedPartition", "Variant", "register_variant"]


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'cbnirl.models' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_PUBLIC})
