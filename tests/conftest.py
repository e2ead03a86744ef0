"""Test session set-up: confine DDS to loopback before anything imports or initialises rclpy.

pytest imports this file before collecting any test module, so the environment below is in place
before the first ``import rclpy`` and every ``rclpy.init``. ``make test`` already sets the same
variables through tools/ros_env.sh; a bare ``pytest`` gets them here.

- ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the Fast DDS loopback profile are forced: an
  unset range means multicast discovery on every interface, which is not allowed on these machines.
- ``RMW_IMPLEMENTATION`` and ``ROS_DOMAIN_ID`` keep the caller's value; the domain is otherwise
  random per run (1..100), so concurrent test runs do not see each other's nodes.
- ``HYBRID_EM_KERNEL_CHECKS=1``: every call of an ahead-of-time compiled kernel checks its
  arguments' types (hybrid_em.aot), in this process and the nodes and commands it starts, so the
  suite shows that the core's callers pass what the exports take.
"""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

_REPO_ROOT = Path(__file__).resolve().parent.parent
LOOPBACK_PROFILE = _REPO_ROOT / "tools" / "dds" / "fastdds_loopback.xml"

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LOOPBACK_PROFILE)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
os.environ["HYBRID_EM_KERNEL_CHECKS"] = "1"

# The ROS packages' ROS-free modules (the launcher's options, readiness, faults; bag repair) are
# tested without a colcon build too: their sources come after the installed packages, if any.
sys.path.extend(str(p.parent) for p in sorted(_REPO_ROOT.glob("*/setup.py")))

# Fixtures for node tests; imported here so that every test module can use them by name.
from ros_helpers import ros_context, ros_executor  # noqa: E402, F401


def pytest_report_header(config) -> str:  # noqa: ANN001 (pytest hook signature)
    """Show the DDS settings in pytest's header, so a log tells which domain a run used."""
    return (
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} "
        f"RMW_IMPLEMENTATION={os.environ['RMW_IMPLEMENTATION']} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}"
    )


def pytest_sessionfinish(session, exitstatus) -> None:  # noqa: ANN001 (pytest hook signature)
    """Remove Fast DDS shared-memory segments left by processes the tests killed (SIGKILL tests,
    the flight's last-resort kill). ``fastdds shm clean`` removes only segments no live process
    holds, so concurrent runs are not disturbed."""
    import shutil
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("fastdds")
    tool = str(exe) if exe.exists() else shutil.which("fastdds")
    if tool:
        subprocess.run([tool, "shm", "clean"], capture_output=True, timeout=30, check=False)
