"""``moe-demo suite --backend ray``: the same jobs as Ray tasks (``pip install .[ray]``).

Results come back as they finish and go through the same JSONL writer as the local pool, so
results and ``--resume`` behave the same. Connects to a running cluster when ``RAY_ADDRESS``
is set, else starts a local instance with ``workers`` CPUs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from demo.errors import UserError


def ray_map(fn: Callable[[Any], Any], jobs: Sequence, workers: int) -> Iterator[Any]:
    """Yield ``fn(job)`` for every job as Ray tasks finish (one CPU each)."""
    try:
        import ray
    except ImportError:
        raise UserError(
            "the ray backend needs Ray: pip install '.[ray]' (or use --backend local)"
        ) from None
    if not ray.is_initialized():
        if os.environ.get("RAY_ADDRESS"):
            ray.init(address=os.environ["RAY_ADDRESS"], log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(fn)
    pending = [remote.remote(job) for job in jobs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])
