"""Offline analysis of bus recordings: the estimator and the detector re-run on a log.

``read_log`` turns an MCAP recording (``rmae record``, ``rmae sim run``) into the ordered events a
service would have seen; ``rerun`` feeds them to the estimator's and detector's own cores and
gives the timeline of d_j, flags and θ_est; ``write_outputs`` writes it as JSON, CSV and plots.
``rmae analyze`` (cli/analyze.py) is the command.
"""

from experiments.analysis.log import AnalyzeInputError, LogEvent, RecordedLog, read_log
from experiments.analysis.outputs import write_outputs
from experiments.analysis.rerun import (
    Analysis,
    AnalysisParams,
    compare_detections,
    compare_estimates,
    rerun,
)

__all__ = [
    "Analysis",
    "AnalysisParams",
    "AnalyzeInputError",
    "LogEvent",
    "RecordedLog",
    "compare_detections",
    "compare_estimates",
    "read_log",
    "rerun",
    "write_outputs",
]
