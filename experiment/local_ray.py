"""A local Ray instance that listens on the loopback interface only.

``ray.init()`` without an address starts a GCS server, raylets, a runtime-env agent and
workers; on Linux each of them listens on every interface (``*``), and passing
``_node_ip_address="127.0.0.1"`` does not help, because ``ray.init`` replaces a loopback
address by the machine's network address (``services.resolve_ip_for_localhost``) unless Ray is
told it is not a cluster node (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, the setting that Ray
itself uses on macOS and Windows). :func:`start_local_ray` sets both, so that every process of
the instance listens on ``127.0.0.1`` (IPv4, or ``::ffff:127.0.0.1``), and turns the dashboard
off. Joining a cluster (``ray.init(address=...)``) is left to Ray's own settings.
"""

from __future__ import annotations

import os
from typing import Any

LOCAL_ONLY = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""The environment variable that makes Ray take its node address from the loopback
interface; the Ray processes this process starts inherit it."""
LOOPBACK = "127.0.0.1"
"""The address every process of the local instance listens on."""


def start_local_ray(num_cpus: int | None = None, **options: Any) -> None:
    """``ray.init(num_cpus=..., **options)`` of a new local instance on the loopback interface
    only, with the dashboard off.

    Args:
        num_cpus: the instance's CPUs (Ray's default: every core).
        options: more keyword arguments of ``ray.init`` (``log_to_driver``, ...); not
            ``address``.
    """
    if "address" in options:
        raise ValueError("start_local_ray starts a local instance; join a cluster with ray.init")
    os.environ[LOCAL_ONLY] = "0"
    import ray
    from ray._private import ray_constants

    # Read once when ray is imported: set it too in case ray was imported before.
    ray_constants.ENABLE_RAY_CLUSTER = False
    options.setdefault("include_dashboard", False)
    ray.init(num_cpus=num_cpus, _node_ip_address=LOOPBACK, **options)
