"""``ROS_DOMAIN_ID``: the one parser (the CLI checks it before anything starts, the dds transport opens its
participant on it, ``demo`` passes it on).  A leaf module: it imports only the error type, so a transport may
use it."""

from __future__ import annotations

import os
from collections.abc import Mapping

from taskupdate_ros.errors import TaskUpdateError

MAX_DOMAIN_ID = 232  # the largest domain whose DDS ports fit (ROS 2's range 0..232)


def domain_id_from_env(environ: Mapping[str, str] | None = None) -> int | None:
    """``ROS_DOMAIN_ID`` as an int, None if unset; an empty, non-integer or out-of-range value is an error."""
    env = os.environ if environ is None else environ
    if "ROS_DOMAIN_ID" not in env:
        return None
    raw = env["ROS_DOMAIN_ID"]
    if not raw.strip():
        raise TaskUpdateError("ROS_DOMAIN_ID is set but empty (unset it, or give an integer 0..232)")
    try:
        value = int(raw.strip())
    except ValueError:
        raise TaskUpdateError(f"ROS_DOMAIN_ID={raw!r} is not an integer (0..{MAX_DOMAIN_ID})") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise TaskUpdateError(f"ROS_DOMAIN_ID={value} is outside 0..{MAX_DOMAIN_ID}")
    return value
