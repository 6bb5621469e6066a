"""Split-merge moves of the generic kernel: the fast kernel's sequentially allocated
merge-split move (:mod:`cbnirl.inference.sampler.split_merge`) on the quantities the model
itself gives.

A block's marginal likelihood sums one slot's parameters out of the mixture table
(:mod:`cbnirl.inference.generic.mixture`) under their prior, read from the model's slot sites;
the partition's prior is the model's log-probability of the sites that score the selector. The
move is exact when the slots' prior is the same for every slot and independent of the rest,
which :func:`check_exchangeable` tests at the start; it runs between the selector's block and
the slots' block, which then redraws every slot's parameters.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from cbnirl.inference.generic.program import Program
from cbnirl.inference.sampler.split_merge import metropolis_moves, propose_from
from cbnirl.models.errors import ModelInputError


def slot_log_prior(prog: Program, latent: dict, slot: int = 0) -> jnp.ndarray:
    """Normalised log prior of one slot's parameters over the slot space ``(V,)``."""
    mix, space = prog.mixture, prog.space
    joint = {n: jnp.asarray(v) for n, v in space.joint.items()}

    def one(v):
        lat = dict(latent)
        for name in space.sites:
            lat[name] = lat[name].at[slot].set(joint[name][v])
        lp, _ = prog.log_probs(lat)
        return sum(jnp.sum(lp[s]) for s in mix.slot_sites)

    out = jax.lax.map(one, jnp.arange(space.size), batch_size=256)
    return out - jax.nn.logsumexp(out)


def partition_log_prior(prog: Program, latent: dict, z: jnp.ndarray) -> jnp.ndarray:
    """The model's log-probability of the selector's own terms at ``z``."""
    lp, _ = prog.log_probs({**latent, prog.mixture.selector: z})
    return sum((jnp.sum(lp[s]) for s in prog.partition_sites()), jnp.zeros(()))


def check_exchangeable(prog: Program, latents) -> None:
    """Raise unless every slot has the same prior at each of ``latents``."""
    for latent in latents:
        first = np.asarray(slot_log_prior(prog, latent, 0))
        for k in range(1, prog.mixture.num_slots):
            other = np.asarray(slot_log_prior(prog, latent, k))
            if not np.allclose(first, other, atol=1e-5):
                raise ModelInputError(
                    f"split-merge: slot {k}'s prior differs from slot 0's; the move needs "
                    "exchangeable slots (set split_merge=0 for this model)"
                )


def moves(prog: Program, latent: dict, table, log_w, key, n_moves: int, beta, inv_t) -> dict:
    """``n_moves`` split-merge moves on the selector."""
    sel = prog.mixture.selector
    if n_moves == 0 or prog.num_obs < 2:
        return latent
    by_obs = table.T

    def propose(z, k):
        return propose_from(
            z,
            k,
            by_obs,
            log_w,
            lambda x: partition_log_prior(prog, latent, x),
            prog.mixture.num_slots,
            beta,
            inv_t,
        )

    z, _ = metropolis_moves(latent[sel], key, propose, n_moves)
    return {**latent, sel: z}
