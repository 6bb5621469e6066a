"""cbnirl.inference.replay: a fit as a coordinate-free task, replayed in a new world
(docs/architecture.md, "Prediction in a new world").

:mod:`~.task` turns the posterior mode into a :class:`~.task.LearnedTask` (per leg the subgoal's
features and a band, by one of the leg rules); :mod:`~.predict` replays it on a new roadmap
(subgoals mapped by their features inside their bands, bands widened where broken, legs planned
in the narrowest centred sub-band); :mod:`~.tool` does the same on tool poses, checking the
moves a path uses for contact.
"""
