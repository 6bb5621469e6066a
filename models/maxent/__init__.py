"""Maximum-entropy IRL (Ziebart et al. 2008, Algorithm 1) over state rewards ``r(s)``.

Paths run from a start distribution until they first reach a terminal state (the goal). Their
distribution is ``P(zeta) = exp(sum_t r(s_t)) / Z(s_0)``, both endpoints' rewards included. In
log space, with ``log Z`` the log partition function over the paths of at most ``k`` steps::

    log Za(s, a) = r(s) + log sum_s' T(s, a, s') Z(s')
    log Z(s)     = logsumexp_a log Za(s, a)          (s not terminal)
    log Z(g)     = r(g)                              (g terminal: paths end there)

The backward pass iterates this from ``log Z = r`` on the terminals (``-inf`` elsewhere) and
returns the local action probabilities ``pi(a | s) = Za(s, a) / Z(s)``; the forward pass
propagates the start distribution under ``pi``, terminal states absorbing and ending the path, and
sums the state visitation frequencies (SVF) over the horizon. For deterministic transitions,
where both passes have converged, ``d log P(zeta) / d r = mu_D - E[mu]`` exactly: the
demonstration's visit counts minus the expected SVF, and ``features.T @ (mu_D - E[mu])`` for a
linear reward ``r = features @ w``. With stochastic transitions the forward pass does not tilt
outcomes by ``Z(s')``, so the same formula is Ziebart et al.'s (2008) approximate gradient.

``absorbing=False`` is the paper's (and the ``irl_maxent`` package's) literal Algorithm 1: the
terminal starts at ``Z = 1`` and is then updated like any other state, so ``Z`` counts paths of
exactly ``horizon`` steps that end on a terminal; the forward pass is the same in both modes.

Transitions are either a roadmap graph (``neighbors[s, a]`` is the deterministic successor;
padded self-loop slots are not actions unless kept) or a dense ``(S, A, S')`` tensor. The
functions are jitted, pure and follow the dtype of ``reward`` (float32 unless 64-bit mode is on,
e.g. inside ``jax.enable_x64(True)``).

Modules, every public name re-exported here: :mod:`~cbnirl.models.maxent.graph` (dynamics and
inputs), :mod:`~cbnirl.models.maxent.passes` (the two passes) and
:mod:`~cbnirl.models.maxent.gradient` (the gradient and the likelihood built on them).
"""

from cbnirl.models.maxent.gradient import RewardGradient as RewardGradient
from cbnirl.models.maxent.gradient import feature_gradient as feature_gradient
from cbnirl.models.maxent.gradient import log_likelihood as log_likelihood
from cbnirl.models.maxent.gradient import reward_gradient as reward_gradient
from cbnirl.models.maxent.graph import Transitions as Transitions
from cbnirl.models.maxent.graph import dense_transitions as dense_transitions
from cbnirl.models.maxent.graph import empirical_svf as empirical_svf
from cbnirl.models.maxent.graph import graph_transitions as graph_transitions
from cbnirl.models.maxent.graph import terminal_mask as terminal_mask
from cbnirl.models.maxent.passes import RESCALE as RESCALE
from cbnirl.models.maxent.passes import Backward as Backward
from cbnirl.models.maxent.passes import Forward as Forward
from cbnirl.models.maxent.passes import backward_pass as backward_pass
from cbnirl.models.maxent.passes import forward_pass as forward_pass
