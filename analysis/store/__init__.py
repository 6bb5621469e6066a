"""cbnirl.analysis.store: what is written to disk, and how (docs/file-formats.md).

:mod:`~.run` saves and loads run directories (``config.json``, ``posterior.nc``, ``mode.json``,
``metrics.json``, ``report.html``); :mod:`~.io` writes files and folders atomically;
:mod:`~.provenance` records config, seed, package versions and git commit;
:mod:`~.roadmap_cache` keeps tool roadmaps shared between the plans of one initial pose.
"""
