"""Fault detection and isolation: EKF banks, hypothesis test, LOCE and severity (MODEL.md §4-6).

Entry point: :class:`host.estimation.estimator.FaultEstimator`.
"""
