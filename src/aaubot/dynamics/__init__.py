"""Dynamics, actuator and contact models of seed ch. 5 (docs/dynamics.md).

Modules (import them directly; this package import stays light, without Pinocchio):
``phases`` (SupportPhase, eq. 5.35), ``motor`` (5.3), ``contact`` (App. D),
``phase_estimator`` (5.6), ``rigid`` (5.5), ``linear`` (5.29-5.30, 7.1-7.5), ``dsp``
(5.31-5.33), ``bench``.
"""
