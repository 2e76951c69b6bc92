"""The offline report: reads run folders (never the training code) and writes Table I, learning curves
and a self-contained report.html."""

from .write import Report, write_report

__all__ = ["Report", "write_report"]
