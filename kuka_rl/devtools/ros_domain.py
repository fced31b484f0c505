"""ROS_DOMAIN_ID as every kuka_rl tool reads it (``launch``, and the topic, node and bag tools before they
start rclpy): checked here because rcl's own failure on a bad value is a traceback (not a number) or a bare
Fast DDS log line and exit 1 (out of range). No rclpy import: the launcher shares it."""

from __future__ import annotations

import os
from collections.abc import Mapping

MAX_DOMAIN_ID = 232  # Fast DDS's largest on Linux


def domain_id(environ: Mapping[str, str] | None = None) -> int:
    """The domain ROS_DOMAIN_ID names, 0 when it is unset or empty; a ``ValueError`` saying what is wrong."""
    environ = os.environ if environ is None else environ
    given = environ.get("ROS_DOMAIN_ID", "").strip()
    if given and not (given.isascii() and given.isdigit()):  # int() would also take "1_0" and "+5"
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..{MAX_DOMAIN_ID}, got {given!r}")
    domain = int(given) if given else 0
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0..{MAX_DOMAIN_ID}, got {domain}")
    return domain
