"""Baselines of the paper's Sec. 5: MaxEnt IRL (Ziebart et al. 2008) and Deep MaxEnt IRL
(Wulfmeier et al. 2015), learned from one demonstration on a roadmap, and the trajectory each
produces from its learned reward.

Both maximise the MaxEnt log-likelihood of the demonstration's state path (:mod:`cbnirl.models.
maxent`: paths from the start that end on reaching the goal, undiscounted) with Adam (optax):

* MaxEnt: a linear reward ``r = phi @ w`` over the (standardised) state features plus a constant
  (bias) feature, the per-step cost without which a path length cannot be matched;
  ``dL/dw = -phi.T @ (mu_D - E[mu])``.
* Deep MaxEnt: an MLP ``r = f_theta(phi)``; the state-reward gradient ``mu_D - E[mu]`` is
  back-propagated through the network (``jax.vjp``), with L2 weight decay on its weights.

:func:`greedy_rollout` is the trajectory a baseline produces: the optimal policy of the learned
reward with the goal absorbing (hard value iteration), followed from the start along roadmap edges.

This module is the public facade; the code lives in :mod:`cbnirl.inference.baselines.maxent`
(:class:`MaxEntConfig`, :class:`MaxEntResult`, :class:`History`, :func:`standardize_features`,
:func:`fit_maxent` and the set-up both fits share), :mod:`cbnirl.inference.baselines.deep_maxent`
(:class:`DeepMaxEntConfig`, :class:`DeepMaxEntResult`, :func:`init_mlp`, :func:`mlp_reward`,
:func:`fit_deep_maxent`) and :mod:`cbnirl.inference.baselines.rollout` (:class:`Rollout`,
:func:`greedy_rollout`).
"""

from cbnirl.inference.baselines.deep_maxent import DeepMaxEntConfig as DeepMaxEntConfig
from cbnirl.inference.baselines.deep_maxent import DeepMaxEntResult as DeepMaxEntResult
from cbnirl.inference.baselines.deep_maxent import fit_deep_maxent as fit_deep_maxent
from cbnirl.inference.baselines.deep_maxent import init_mlp as init_mlp
from cbnirl.inference.baselines.deep_maxent import mlp_reward as mlp_reward
from cbnirl.inference.baselines.maxent import History as History
from cbnirl.inference.baselines.maxent import MaxEntConfig as MaxEntConfig
from cbnirl.inference.baselines.maxent import MaxEntResult as MaxEntResult
from cbnirl.inference.baselines.maxent import fit_maxent as fit_maxent
from cbnirl.inference.baselines.maxent import standardize_features as standardize_features
from cbnirl.inference.baselines.rollout import Rollout as Rollout
from cbnirl.inference.baselines.rollout import greedy_rollout as greedy_rollout
