"""cbnirl.analysis.report.html."""
