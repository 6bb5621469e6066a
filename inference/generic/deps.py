"""Which latent sites each output of a function depends on, read from its jaxpr.

The generic kernel scores a block with the sites whose log-probability depends on it and no
others; this module finds them. The walk is conservative: an equation's outputs depend on every
input any of its inputs depends on (sub-jaxprs of calls are walked, loops are not), so a site is
never left out that matters, and at worst one is kept that does not. Written by hand: JAX has no
public dependency query on jaxprs.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
from jax.extend import core as jex_core

_SUB_JAXPR_PARAMS = ("jaxpr", "call_jaxpr", "fun_jaxpr")
# Primitives that call their sub-jaxpr once, inputs to inputs and outputs to outputs: walked.
# Any other equation (scan, while, cond, ...) gives every output all its inputs' dependencies.
_CALLS = frozenset(
    {
        "pjit",
        "jit",
        "closed_call",
        "core_call",
        "remat",
        "checkpoint",
        "custom_jvp_call",
        "custom_vjp_call",
        "custom_vjp_call_jaxpr",
    }
)


def _sub_jaxpr(eqn):
    if eqn.primitive.name not in _CALLS:
        return None
    for name in _SUB_JAXPR_PARAMS:
        sub = eqn.params.get(name)
        if sub is None:
            continue
        inner = getattr(sub, "jaxpr", sub)  # ClosedJaxpr or Jaxpr
        if hasattr(inner, "eqns") and len(inner.invars) == len(eqn.invars):
            return inner
    return None


def _walk(jaxpr, in_deps: list[frozenset]) -> list[frozenset]:
    env: dict = {}

    def read(v) -> frozenset:
        if isinstance(v, jex_core.Literal):
            return frozenset()
        return env.get(v, frozenset())

    for var, dep in zip(jaxpr.invars, in_deps, strict=True):
        env[var] = dep
    for eqn in jaxpr.eqns:
        deps = [read(v) for v in eqn.invars]
        inner = _sub_jaxpr(eqn)
        if inner is not None and len(inner.outvars) == len(eqn.outvars):
            outs = _walk(inner, deps)
        else:
            union = frozenset().union(*deps) if deps else frozenset()
            outs = [union] * len(eqn.outvars)
        for var, dep in zip(eqn.outvars, outs, strict=True):
            env[var] = dep
    return [read(v) for v in jaxpr.outvars]


def dependencies(fn: Callable[[dict], dict], inputs: dict) -> dict[str, frozenset[str]]:
    """For ``fn(inputs) -> {name: array}``, the keys of ``inputs`` each output depends on.

    Parameters
    ----------
    fn : callable
        A function of a dict of arrays returning a dict of arrays (traced once, not run).
    inputs : dict
        Example inputs (their shapes and dtypes are what matter).
    """
    closed, out_shape = jax.make_jaxpr(fn, return_shape=True)(inputs)
    leaves, _ = jax.tree_util.tree_flatten_with_path(inputs)
    in_deps = [frozenset({_top_key(path)}) for path, _ in leaves]
    out_leaves, out_tree = jax.tree_util.tree_flatten_with_path(out_shape)
    outs = _walk(closed.jaxpr, in_deps)
    result: dict[str, frozenset[str]] = {}
    for (path, _), dep in zip(out_leaves, outs, strict=True):
        key = _top_key(path)
        result[key] = result.get(key, frozenset()) | dep
    for key in out_shape:  # outputs with no array leaves depend on nothing
        result.setdefault(key, frozenset())
    return result


def _top_key(path) -> str:
    entry = path[0]
    return str(getattr(entry, "key", getattr(entry, "name", entry)))
