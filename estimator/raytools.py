"""Running work on a Ray cluster (the optional ``sunlit[ray]`` extra): connecting, and waiting on tasks with
a progress bar. ``sunlit render --ray`` (:mod:`datagen.ray_render`) and
``sunlit eval estimator --ray`` build on it.

Without an address a local Ray instance is started on this machine; with one (``ray://host:10001`` or
``host:6379``, or ``auto``), the driver joins that cluster. Every node needs sunlit installed in the same
environment (``pip install 'sunlit[ray]'``), as the tasks import it.
"""

from __future__ import annotations

from .core.errors import InputError

LOCAL = "local"  # the value argparse gives --ray without an address


def ray_module():
    try:
        import ray
    except ImportError as exc:
        raise InputError("--ray: Ray is not installed; install the extra with `pip install 'sunlit[ray]'`") from exc
    return ray


def init_ray(address: str | None = None, num_cpus: int | None = None):
    """Connect to ``address`` or start a local instance (``None`` / ``local``); reuses a live connection."""
    ray = ray_module()
    if ray.is_initialized():
        return ray
    kw = {"include_dashboard": False, "logging_level": "WARNING", "log_to_driver": True}
    try:
        if address in (None, "", LOCAL):
            ray.init(num_cpus=num_cpus, **kw)
        else:
            ray.init(address=address, **kw)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        raise InputError(f"--ray: cannot connect to the Ray cluster at {address!r} ({exc})") from exc
    return ray


def cluster_cpus(ray) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def driver_node_affinity(ray):
    """A scheduling strategy that keeps an actor on the driver's node (where --out lives)."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    return NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)


def wait_all(ray, refs: list, bar=None, poll=None, interval: float = 0.5) -> list:
    """Results of ``refs`` in order, updating ``bar`` as each finishes (or by ``poll()`` -> done count)."""
    pending = list(refs)
    while pending:
        _, pending = ray.wait(pending, num_returns=len(pending), timeout=interval)
        if bar is not None:
            done = poll() if poll else len(refs) - len(pending)
            bar.update(done - bar.n)
    return ray.get(refs)
