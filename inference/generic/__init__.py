"""cbnirl.inference.generic: blocked Gibbs whose conditionals come from the model itself
(docs/architecture.md, "Generic blocked Gibbs").

:mod:`~.sites` reads a model's latent sites, supports and likelihood from its trace;
:mod:`~.deps` finds which sites each term depends on from its jaxpr; :mod:`~.blocks` declares
blocks and enumerates their candidates; :mod:`~.mixture` tabulates a declared slot mixture;
:mod:`~.program` plans it all once per fit; :mod:`~.sweep` and :mod:`~.step` are the pure sweep
and step; :mod:`~.split_merge` the split-merge moves; :mod:`~.kernel` the ``MCMCKernel``;
:mod:`~.compose` its composition with NUTS for continuous sites.
"""
