"""Sensor calibration commands (`aaubot calibrate ...`); the mathematics lives next to the
devices (:mod:`aaubot.platform.calibration`)."""
