"""Run a command without the permission to use real-time scheduling or to lock memory, as a
user without a realtime group has it: RLIMIT_RTPRIO and RLIMIT_MEMLOCK 0 and, for root,
CAP_SYS_NICE and CAP_IPC_LOCK dropped from the bounding set before the command is executed.

    python unprivileged.py COMMAND [ARGS...]
"""

from __future__ import annotations

import ctypes
import os
import resource
import sys

PR_CAPBSET_DROP, CAP_IPC_LOCK, CAP_SYS_NICE = 24, 14, 23


def main() -> None:
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    resource.setrlimit(resource.RLIMIT_MEMLOCK, (0, 0))
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (CAP_SYS_NICE, CAP_IPC_LOCK):
        libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0)  # fails (EPERM) where it is not held
    os.execvp(sys.argv[1], sys.argv[1:])


if __name__ == "__main__":
    main()
