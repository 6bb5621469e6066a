"""Blocks of the generic kernel: which latent values are drawn jointly, their candidate values,
and which of the model's terms score them (docs/architecture.md, "Generic blocked Gibbs").

A :class:`Block` names sites and, optionally, a plate. With a plate, the block is drawn once per
element of the plate, jointly over the sites' values there (each slot's ``(g_j, c_j, m_j)``);
without, once per scalar element of its one site (each ``z_i``). :func:`default_blocks` makes
one block per plate shared by sites, and an element-by-element block for every other site.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cbnirl.inference.generic.sites import ModelSpec, SiteSpec
from cbnirl.models.errors import ModelInputError

# Beyond this many candidate values one block would hold too large a score table.
MAX_CANDIDATES = 2_000_000


@dataclass(frozen=True)
class Block:
    """Sites drawn jointly.

    Attributes
    ----------
    sites : the site names.
    plate : draw the block once per element of this plate, jointly over the sites' values at
        that element; ``None``: once per scalar element of its single site.
    """

    sites: tuple[str, ...]
    plate: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sites", tuple(self.sites))
        if not self.sites:
            raise ModelInputError("block: expected at least one site")
        if self.plate is None and len(self.sites) != 1:
            raise ModelInputError(
                f"block {self.sites}: sites drawn jointly need the plate they share"
            )


def default_blocks(spec: ModelSpec) -> tuple[Block, ...]:
    """One block per plate shared by sites (jointly at each element), and one element-by-element
    block per other site, in the order the model samples them."""
    groups: dict[str, list[str]] = {}
    order: list[Block | str] = []
    for site in spec.latent:
        if len(site.plates) == 1:
            plate = site.plates[0][0]
            if plate not in groups:
                groups[plate] = []
                order.append(plate)
            groups[plate].append(site.name)
        else:
            order.append(Block((site.name,)))
    return tuple(Block(tuple(groups[x]), x) if isinstance(x, str) else x for x in order)


def element_count(site: SiteSpec, plate: str | None) -> tuple[int, tuple[int, ...]]:
    """``(number of slices, shape of one slice's value)`` of a site in a block."""
    if plate is None:
        return math.prod(site.shape), ()
    axes = dict(site.plates)
    if plate not in axes or axes[plate] != 0 or len(site.plates) != 1:
        raise ModelInputError(
            f"block: site {site.name!r} must lie in plate {plate!r} alone, as its first axis"
        )
    return site.shape[0], tuple(site.shape[1:])


def element_values(site: SiteSpec, elem_shape: tuple[int, ...]) -> np.ndarray:
    """Every value of one slice of ``site``, ``(S, *elem_shape)``, in row-major order of its
    scalar elements (the order :func:`element_index` numbers them in)."""
    n = math.prod(elem_shape)
    combos = np.array(list(itertools.product(range(site.size), repeat=n)), np.int64)
    return (site.lower + combos).reshape((len(combos), *elem_shape)).astype(site.dtype)


class BlockPlan(NamedTuple):
    """A block's static plan: its slices, candidates and the terms that score them."""

    block: Block
    n_slices: int
    candidates: dict  # site -> (C, *slice shape) candidate values, jointly indexed
    direct: tuple[str, ...]  # sites scored by evaluating the model once per candidate
    direct_lik: tuple[str, ...]  # among them, the likelihood sites (raised to a power)
    role: str  # how the mixture table scores it: "slots", "selector", "ancestor" or "none"
    # Block sites of the block's plate whose distribution depends on no latent site: element j
    # of their log-probability is all that depends on slice j, tabulated (C, slices) per fit.
    static: tuple[str, ...] = ()
    # The block's own site, when its distribution offers ``element_log_probs(value, index)``.
    element: str | None = None


def candidates(spec: ModelSpec, block: Block) -> tuple[int, dict]:
    """The block's slice count and its joint candidate values, product over its sites in order
    (the first site's value varies slowest)."""
    per_site, n_slices = [], None
    for name in block.sites:
        site = spec.site(name)
        n, elem = element_count(site, block.plate)
        if n_slices is not None and n != n_slices:
            raise ModelInputError(f"block {block.sites}: its sites differ in plate size")
        n_slices = n
        per_site.append(element_values(site, elem))
    total = math.prod(len(v) for v in per_site)
    if total > MAX_CANDIDATES:
        raise ModelInputError(
            f"block {block.sites}: {total} joint values are too many to enumerate "
            f"(at most {MAX_CANDIDATES}); declare smaller blocks for this variant"
        )
    grid = np.indices([len(v) for v in per_site]).reshape(len(per_site), -1)
    return n_slices, {
        name: vals[idx] for name, vals, idx in zip(block.sites, per_site, grid, strict=True)
    }


def check_blocks(spec: ModelSpec, blocks: tuple[Block, ...]) -> None:
    """Every latent discrete site in exactly one block."""
    names = [s for b in blocks for s in b.sites]
    latent = {s.name for s in spec.latent}
    unknown = sorted(set(names) - latent)
    if unknown:
        raise ModelInputError(f"blocks: {unknown} are not latent discrete sites of the model")
    twice = sorted({s for s in names if names.count(s) > 1})
    if twice:
        raise ModelInputError(f"blocks: {twice} appear in more than one block")
    missing = sorted(latent - set(names))
    if missing:
        raise ModelInputError(f"blocks: {missing} are in no block")
