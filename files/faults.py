"""Named fault points, so that crash tests kill a run at an exact place instead of a moment.

Long work (training, the experiment runner, recordings) calls :func:`fault_point` at the
places where a crash matters: every imitation epoch of the robot, every RL episode, every
test episode, just before a file's atomic rename. Normally it does nothing (one environment
lookup). With

    CROWDNAV_PZ_FAULT=<point>@<n>[:<action>]

in the environment, the ``n``-th time (1-based, counted per process) this process reaches
``<point>`` it performs ``<action>``:

* ``kill`` (default): ``SIGKILL`` to this process, as ``kill -9`` or the OOM killer would;
* ``killgroup``: ``SIGKILL`` to this process's whole process group (the experiment runner
  and its worker processes at once, as when a job scheduler or a reboot ends the job);
* ``sigint``: ``SIGINT`` to this process (a Ctrl-C at exactly that point);
* ``enospc``: raise ``OSError(ENOSPC)`` (a full disk).

Points: ``imitation.epoch``, ``rl.episode`` (an RL episode played and learned from, before
its row is written), ``evaluation.episode``, ``experiment.wait`` (the experiment runner's
main process, once a second while learnings run), and ``write:<file name>`` (the file's contents are
written and synced to a temporary sibling, not yet renamed over the file), e.g.
``write:checkpoint.pt`` or ``write:rl_episodes_0.rrd``.

The tests in ``tests/files/test_faults.py`` use it to show that every kill leaves a run that
``--resume`` finishes with the same bytes as an uninterrupted run.
"""

from __future__ import annotations

import errno
import os
import signal

ENV_VAR = "CROWDNAV_PZ_FAULT"
"""The environment variable that arms a fault point."""

ACTIONS = ("kill", "killgroup", "sigint", "enospc")
"""What an armed fault point can do."""

_hits: dict[str, int] = {}


def parse_fault(text: str) -> tuple[str, int, str]:
    """``"<point>@<n>[:<action>]"`` as ``(point, n, action)``; ``ValueError`` when malformed."""
    spec, action = text, "kill"
    head, colon, tail = text.rpartition(":")
    if colon and "@" not in tail:  # a trailing ":<action>" (point names may hold ':')
        spec, action = head, tail
    point, at, count = spec.rpartition("@")
    if not at or not point:
        raise ValueError(f"{ENV_VAR}={text!r} must look like <point>@<n>[:<action>]")
    try:
        n = int(count)
    except ValueError:
        raise ValueError(f"{ENV_VAR}={text!r}: n={count!r} must be an integer >= 1") from None
    if n < 1:
        raise ValueError(f"{ENV_VAR}={text!r}: n={n} must be >= 1")
    if action not in ACTIONS:
        raise ValueError(f"{ENV_VAR}={text!r}: action {action!r} must be one of {ACTIONS}")
    return point, n, action


def fault_point(point: str) -> None:
    """Reach ``point``: perform the armed action if this is its ``n``-th arrival, else nothing."""
    text = os.environ.get(ENV_VAR)
    if not text:
        return
    armed, n, action = parse_fault(text)
    if armed != point:
        return
    _hits[point] = _hits.get(point, 0) + 1
    if _hits[point] != n:
        return
    if action == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    elif action == "killgroup":
        os.killpg(os.getpgrp(), signal.SIGKILL)
    elif action == "sigint":
        os.kill(os.getpid(), signal.SIGINT)
    else:
        raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (injected at {point})")
