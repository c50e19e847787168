"""Suite-wide test organisation.

`scripts/test.sh` runs the suite in two phases: first every test not marked ``realtime``
on two pytest-xdist workers (one per core of the project's machine), then the
``realtime`` tests one at a time with nothing else running.  A ``realtime`` test asserts
something that depends on wall-clock deadlines being met by several cooperating
processes or threads (no lost CAN sample at 250 Hz, every serial frame received, a
watchdog firing within its window): run beside a simulation on the other core it measures
the machine's load, not the code.  Lockstep tests (the simulator and the platform in
lockstep, the walks) do not depend on the wall clock and stay in the parallel phase.

The files below are ``realtime`` as a whole; a single test elsewhere can take
``@pytest.mark.realtime`` itself.
"""

from __future__ import annotations

from pathlib import Path

import pytest

_HERE = Path(__file__).parent

#: test files whose every test depends on wall-clock deadlines (see the module docstring)
REALTIME_FILES = (
    "platform/can/test_can_epos.py",
    "platform/can/test_can_hub.py",
    "platform/can/test_can_safety.py",
    "platform/serial/test_selftest_ext.py",
    "platform/serial/test_serial_cli.py",
    "platform/serial/test_serial_devices.py",
    "platform/servers/test_platform_faults_mirror.py",
    "platform/servers/test_platform_in_the_loop.py",
    "platform/servers/test_platform_safety_e2e.py",
    "platform/servers/test_platform_up_cli.py",
    "platform/shm/test_shm_seqlock.py",
)


def pytest_collection_modifyitems(config, items):
    realtime = {(_HERE / f).resolve() for f in REALTIME_FILES}
    missing = sorted(str(f) for f in realtime if not f.exists())
    if missing:  # keep the list true to the tree: a renamed file must not silently drop out
        raise pytest.UsageError(f"tests/conftest.py REALTIME_FILES names missing files: "
                                f"{', '.join(missing)}")
    for item in items:
        if Path(item.fspath).resolve() in realtime:
            item.add_marker(pytest.mark.realtime)
