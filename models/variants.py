"""Named model variants: CBN-IRL, BN-IRL and friends, chosen by name (``--method NAME``).

A variant is a NumPyro model with the sites of :func:`~cbnirl.models.model.cbnirl_model`
(``z``, ``g`` and, with constraints, ``c`` and ``m``), a constraint family (which Q tables it
needs) and partition-prior settings. To add one::

    from cbnirl.models.variants import Variant, register_variant
    register_variant(Variant("cbnirl-py05", family="all", discount=0.5,
                             description="CBN-IRL with a heavier-tailed Pitman-Yor prior"))

The blocked Gibbs kernel samples any variant that keeps these sites; a model with other latent
sites needs conditionals of its own.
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
    model : the NumPyro model function.
    """

    name: str
    family: str
    discount: float = 0.0
    description: str = ""
    model: Callable = field(default=cbnirl_model, compare=False)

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
