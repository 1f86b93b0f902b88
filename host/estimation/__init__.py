"""Fault detection and isolation: EKF banks, hypothesis test, LOCE and severity (docs/model.md §4-6).

Entry point: :class:`host.estimation.estimator.FaultEstimator`.
"""
