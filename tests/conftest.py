"""Suite-wide test organisation.

`scripts/test.sh` runs the suite in two phases: first every test not marked ``realtime``
on two pytest-xdist workers (one per core of the project's machine), then the
``realtime`` tests one at a time with nothing else running.  A ``realtime`` test asserts
something that depends on wall-clock deadlines being met by several cooperating
processes or threads (no lost CAN sample at 250 Hz, every serial frame received, a
watchdog firing within its window): run beside a simulation on the other core it measures
the machine's load, not the code.  Lockstep tests (the simulator and the platform in
lockstep, the walks) do not depend on the wall clock and stay in the parallel phase.

The files in ``realtime_files.txt`` are ``realtime`` as a whole, and only they: the second
phase collects just those files, so a ``realtime`` mark on a test elsewhere is refused
(it would run in neither phase).
"""

from __future__ import annotations

from pathlib import Path

import pytest

_HERE = Path(__file__).parent

#: test files whose every test depends on wall-clock deadlines (see the module docstring),
#: listed in ``realtime_files.txt`` (scripts/test.sh reads it too)
REALTIME_FILES = tuple(
    line.strip() for line in (_HERE / "realtime_files.txt").read_text().splitlines()
    if line.strip() and not line.lstrip().startswith("#"))


def pytest_collection_modifyitems(config, items):
    realtime = {(_HERE / f).resolve() for f in REALTIME_FILES}
    missing = sorted(str(f) for f in realtime if not f.exists())
    if missing:  # keep the list true to the tree: a renamed file must not silently drop out
        raise pytest.UsageError(f"tests/realtime_files.txt names missing files: "
                                f"{', '.join(missing)}")
    for item in items:
        if Path(item.fspath).resolve() in realtime:
            item.add_marker(pytest.mark.realtime)
        elif item.get_closest_marker("realtime") is not None:
            raise pytest.UsageError(f"{item.nodeid} is marked realtime outside "
                                    "tests/realtime_files.txt: list its file there")
