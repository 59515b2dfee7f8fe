"""Evaluation in simulation, following the paper's protocol (the only place policy meets sim)."""

from edf_ros.evaluation.report import summarize, write_report
from edf_ros.evaluation.runner import TrialResult, run_trial, run_trials
from edf_ros.evaluation.stats import wilson_interval

__all__ = [
    "TrialResult",
    "run_trial",
    "run_trials",
    "summarize",
    "wilson_interval",
    "write_report",
]
