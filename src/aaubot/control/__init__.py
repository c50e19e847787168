"""Controllers, observers, supervisor and the control loop (seed ch. 7).

Modules: :mod:`~aaubot.control.loop` (the robot-I/O control loop), :mod:`~aaubot.control.
strategy_b` (seed 7.3) and :mod:`~aaubot.control.strategy_a` (seed 7.2), their parts
:mod:`~aaubot.control.posture` (EPOS position loops, dual-motor load sharing),
:mod:`~aaubot.control.torso` (torso LQG), :mod:`~aaubot.control.zmp_pi` (ZMP PI),
:mod:`~aaubot.control.lqg` (LQR, Kalman, reference scaling), the observers
:mod:`~aaubot.control.estimation`, :mod:`~aaubot.control.zmp_estimator`,
:mod:`~aaubot.control.phase_observer`, the :mod:`~aaubot.control.supervisor`, the
:mod:`~aaubot.control.reference` trajectory and the :mod:`~aaubot.control.config` defaults.
Nothing is imported here, so that ``import aaubot.control`` costs nothing.
"""
