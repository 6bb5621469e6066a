"""Which blocked Gibbs kernel samples a model: the generic one, which reads every conditional
from the model, or a fast one registered as a verified specialisation of particular model
functions (docs/architecture.md, "Generic blocked Gibbs").

``auto`` picks the fast kernel for a registered model and the generic one for any other;
``fast`` on a model nothing is registered for is refused, never silently approximated.
``tests/inference/test_kernels.py`` checks that each registered specialisation gives the generic
kernel's conditionals on the same states.
"""

from __future__ import annotations

from collections.abc import Callable

from numpyro.infer.mcmc import MCMCKernel

from cbnirl.inference.generic.kernel import GenericGibbs
from cbnirl.inference.sampler.kernel import BlockedGibbs
from cbnirl.models.errors import ModelInputError
from cbnirl.models.model import cbnirl_model

KERNEL_CHOICES = ("auto", "fast", "generic")

# model function -> the kernel class written for it
FAST_KERNELS: dict[Callable, type] = {cbnirl_model: BlockedGibbs}


def register_fast_kernel(model: Callable, kernel: type) -> None:
    """Declare ``kernel`` a specialisation of ``model`` (it must sample the same conditionals)."""
    FAST_KERNELS[model] = kernel


def resolve_kernel(choice: str, model: Callable, blocks=None) -> str:
    """``"fast"`` or ``"generic"``: the kernel ``choice`` means for ``model``.

    Raises
    ------
    ModelInputError
        An unknown choice, or ``fast`` for a model no fast kernel is registered for (or with
        blocks of its own, which only the generic kernel reads).
    """
    if choice not in KERNEL_CHOICES:
        raise ModelInputError(f"kernel: expected one of {KERNEL_CHOICES}, got {choice!r}")
    registered = model in FAST_KERNELS and blocks is None
    if choice == "fast" and not registered:
        name = getattr(model, "__name__", repr(model))
        why = "declares its own blocks" if model in FAST_KERNELS else "has no fast kernel"
        raise ModelInputError(
            f"kernel: the model {name!r} {why}; only the generic kernel samples it exactly "
            "(use --kernel generic or auto)"
        )
    if choice == "auto":
        return "fast" if registered else "generic"
    return choice


def make_kernel(name: str, model: Callable, blocks=None, **options) -> MCMCKernel:
    """The kernel called ``name`` (``"fast"`` or ``"generic"``, see :func:`resolve_kernel`) for
    ``model``; ``options`` are the samplers' common settings (anneal, betas, split_merge,
    split_merge_replicas)."""
    if name == "fast":
        return FAST_KERNELS[model](model, **options)
    return GenericGibbs(model, blocks=blocks, **options)
