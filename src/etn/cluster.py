"""Ray, the optional engine for work spread over processes and machines.

``etn bench learn --ray`` (``etn.bench.ray_grid``) and ``etn demos --ray`` (``etn.demos``)
reach Ray through this module only. Ray is an optional extra (``pip install -e ".[ray]"``,
``RAY_VERSION``); without it :func:`import_ray` says how to install it.

``address``: ``"local"`` starts a Ray instance on this machine for the duration of
:func:`connected` (its CPUs capped by ``num_cpus``); any other value is passed to
``ray.init`` (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``). A process already
connected to Ray (``ray.is_initialized()``) keeps its connection.
"""

from __future__ import annotations

from contextlib import contextmanager

#: The Ray release etn is tested with (pyproject's ``ray`` extra pins it).
RAY_VERSION = "2.60.0"


def import_ray():
    """The ``ray`` module, or a ``RuntimeError`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RuntimeError(f'--ray needs Ray, an optional extra: pip install -e ".[ray]" '
                           f'(or pip install "ray=={RAY_VERSION}")') from None
    return ray


@contextmanager
def connected(address: str = "local", num_cpus: int | None = None):
    """Yield the ``ray`` module connected to ``address``; a connection made here is closed after."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        if address == "local":
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, logging_level="warning")
        else:
            ray.init(address=address, log_to_driver=False, logging_level="warning")
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()
