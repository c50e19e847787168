"""Serial devices of the platform: Lorenz FTS amplifiers (RS485) and the Xsens MTi IMU.

Protocols (:mod:`.lorenz`, :mod:`.xsens`), drivers (:mod:`.lorenz_driver`,
:mod:`.xsens_driver`), emulators on pseudo-terminals (:mod:`.lorenz_emulator`,
:mod:`.xsens_emulator`), capture decoders (:mod:`.decode`).  See docs/platform-serial.md.
Nothing is imported here, so that importing one protocol does not pull in the rest.
"""
