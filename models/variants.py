"""Named model variants: CBN-IRL, BN-IRL and friends, chosen by name (``--method NAME``).

A variant is a NumPyro model ``model(data: ModelData, hyper: Hyper)``, a constraint family
(which Q tables it needs), partition-prior settings and, optionally, the blocks the generic
kernel draws. To add one, in the package or in a plugin file passed to ``cbnirl fit --variants
FILE.py``::

    from cbnirl.models import Variant, register_variant
    register_variant(Variant("cbnirl-py05", family="all", discount=0.5,
                             description="CBN-IRL with a heavier-tailed Pitman-Yor prior"))

What samples it (:mod:`cbnirl.inference.kernels`): the generic blocked Gibbs kernel samples any
model whose latent sites are discrete with a finite support, every conditional read from the
model itself; continuous latent sites go to NUTS inside the sweep. The fast kernel is a
specialisation of :func:`~cbnirl.models.model.cbnirl_model` alone, tested to give the generic
kernel's conditionals: ``--kernel auto`` (the default) uses it for the variants whose model is
``cbnirl_model`` and the generic kernel for every other model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from cbnirl.models.errors import ModelInputError
from cbnirl.models.layout import FAMILIES
from cbnirl.models.model import cbnirl_model


@dataclass(frozen=True)
class Variant:
    """A model variant.

    Attributes
    ----------
    name : the name users pick it by.
    family : constraint family, ``"all"`` (all candidate features or none, the paper),
        ``"subsets"`` (one switch per feature) or ``"none"`` (BN-IRL).
    discount : Pitman-Yor discount of the partition prior (0: the CRP).
    description : one line for ``--help`` and reports.
    model : the NumPyro model function, ``model(data: ModelData, hyper: Hyper)``.
    blocks : the generic kernel's blocks for this model, in sweep order
        (:class:`cbnirl.inference.generic.blocks.Block`); ``None``: its default blocks.
    """

    name: str
    family: str
    discount: float = 0.0
    description: str = ""
    model: Callable = field(default=cbnirl_model, compare=False)
    blocks: tuple | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ModelInputError(f"family must be one of {FAMILIES}, got {self.family!r}")
        if not 0.0 <= self.discount < 1.0:
            raise ModelInputError(f"discount must lie in [0, 1), got {self.discount}")


REGISTRY: dict[str, Variant] = {}


def register_variant(variant: Variant, replace: bool = False) -> Variant:
    """Make ``variant`` available by name; refuses to shadow one unless ``replace``."""
    if variant.name in REGISTRY and not replace:
        raise ModelInputError(f"variant {variant.name!r} exists (pass replace=True)")
    REGISTRY[variant.name] = variant
    return variant


def get_variant(name: str) -> Variant:
    """The variant called ``name``."""
    try:
        return REGISTRY[name]
    except KeyError:
        known = ", ".join(sorted(REGISTRY))
        raise ModelInputError(f"method: unknown variant {name!r}; known: {known}") from None


for _v in (
    Variant("cbnirl", "all", 0.0, "CBN-IRL: subgoals with all-or-none local constraints (paper)"),
    Variant("bnirl", "none", 0.0, "BN-IRL: subgoals only, no constraints"),
    Variant("cbnirl-subsets", "subsets", 0.0, "CBN-IRL with any subset of candidate features"),
    Variant("cbnirl-py", "all", 0.25, "CBN-IRL with a Pitman-Yor(0.25) partition prior"),
    Variant("bnirl-py", "none", 0.25, "BN-IRL with a Pitman-Yor(0.25) partition prior"),
):
    register_variant(_v)
