"""A ROS_DOMAIN_ID of one's own: test runs and benchmarks on one machine claim a domain no
other run holds, so their graphs never hear each other."""

from __future__ import annotations

import fcntl
import os

FIRST_DOMAIN, DOMAINS = 20, 80     # claimed ids are in 20..99
_held = []                         # the lock files of the claimed ids, open while we run


def claim_domain_id() -> int:
    """Lock and return a ROS domain id in 20..99 that no other process on this machine holds;
    the claim lasts as long as this process."""
    start = os.getpid() % DOMAINS
    for k in range(DOMAINS):
        domain = FIRST_DOMAIN + (start + k) % DOMAINS
        handle = open(f'/tmp/weld_stack_ros_domain_{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held.append(handle)
        return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {FIRST_DOMAIN}..{FIRST_DOMAIN + DOMAINS - 1}: '
                       f'{DOMAINS} runs at once?')
