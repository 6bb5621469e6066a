"""cbnirl.inference.sampler: exact blocked Gibbs sampling of the model, and the posterior's
summaries (docs/architecture.md, "Blocked Gibbs" and "Posterior summaries").

:mod:`~.gibbs` is one sweep (Block 1 on the assignments, optional split-merge moves from
:mod:`~.split_merge`, Block 2 on every slot's subgoal and constraint), on the types of
:mod:`~.state`; :mod:`~.tempering` runs replicas at likelihood powers with swaps;
:mod:`~.kernel` wraps it all as a NumPyro ``MCMCKernel``; :mod:`~.fit` runs the chains of a model
variant on a problem; :mod:`~.posterior` computes the label-invariant quantities and the
posterior mode.
"""
