"""cbnirl.analysis: everything about results, above the inference layer (docs/architecture.md,
"Layers").

Metrics (:mod:`~cbnirl.analysis.metrics`: exact DTW, success), ArviZ diagnostics of
label-invariant quantities (:mod:`~cbnirl.analysis.diagnostics`), the usage and run errors
(:mod:`~cbnirl.analysis.errors`) and the registry of the methods the experiments compare
(:mod:`~cbnirl.analysis.methods`). Sub-packages: ``jobs`` (the work the CLI and the scripts run),
``store`` (run directories and provenance), ``report`` (the HTML report and figures),
``experiments`` (the paper's experiments as sweep tasks) and ``cli`` (the command line).
"""
