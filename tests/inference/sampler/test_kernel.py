"""The kernel as a NumPyro citizen: ArviZ conversion, the model attribute, annealing."""

from __future__ import annotations

import numpyro  # noqa: F401  (before arviz)

# isort: split
import arviz_base as azb
import jax
import jax.numpy as jnp
import numpy as np
from numpyro.infer import MCMC

from cbnirl.inference.sampler.gibbs import Anneal
from cbnirl.inference.sampler.kernel import BlockedGibbs
from cbnirl.models.model import Hyper, ModelData, cbnirl_model


def _data(seed: int = 0):
    rng = np.random.default_rng(seed)
    q = jnp.asarray(rng.random((3, 3, 5, 4)), jnp.float32)
    return ModelData(q, jnp.asarray(rng.integers(0, 4, 5)), jnp.asarray([[0, 0], [1, 2]]))


def _run(kernel, chains=2, samples=200, seed=0):
    mcmc = MCMC(
        kernel,
        num_warmup=50,
        num_samples=samples,
        num_chains=chains,
        chain_method="vectorized",
        progress_bar=False,
    )
    mcmc.run(jax.random.PRNGKey(seed), _data(), Hyper(alpha=3.0, num_slots=3))
    return mcmc


def test_arviz_reads_the_mcmc_run() -> None:
    kernel = BlockedGibbs(cbnirl_model)
    assert kernel.model is cbnirl_model
    tree = azb.from_numpyro(_run(kernel))
    post = tree["posterior"]
    assert {"z", "g", "c", "m"} <= set(post.data_vars)
    assert post.sizes["chain"] == 2 and post.sizes["draw"] == 200


def test_annealing_concentrates_on_high_density_states() -> None:
    plain = _run(BlockedGibbs(cbnirl_model), samples=2000)
    cold = _run(BlockedGibbs(cbnirl_model, anneal=Anneal(0, 50, 0.05)), samples=2000)
    lj_plain = np.asarray(plain.get_extra_fields()["log_joint"])
    lj_cold = np.asarray(cold.get_extra_fields()["log_joint"])
    assert lj_cold.mean() > lj_plain.mean() + 1.0
    assert lj_cold.std() < lj_plain.std()
