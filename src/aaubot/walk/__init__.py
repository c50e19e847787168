"""The main job: the virtual AAU-BOT1 walks (``aaubot walk``).

Modules: :mod:`~aaubot.walk.config` (one configuration tree, ``--set`` overrides),
:mod:`~aaubot.walk.runner` (plan, run, log), :mod:`~aaubot.walk.truth` (ground truth of the
simulator: true phase, support margins, fall), :mod:`~aaubot.walk.summary` (the figures),
:mod:`~aaubot.walk.artefacts` (plots, MCAP, MP4), :mod:`~aaubot.walk.commands` (CLI).
"""
