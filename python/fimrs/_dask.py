"""The Dask backend of :mod:`fimrs.campaign`: runs as tasks on a ``dask.distributed`` cluster.

Dask is an optional dependency (``pip install "fimrs[dask]"``); this module imports it only
when a campaign asks for a cluster. Every run is one task submitted with ``pure=False`` (two
runs with equal arguments are still two runs); results are handed over in the order they
finish (``distributed.as_completed``). On any exception (an interrupt, a failed run) the
pending tasks are cancelled; a task already running on a worker finishes there and its
result is discarded.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

from fimrs.errors import fail

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["INSTALL_HINT", "MissingDependency", "import_distributed", "connected", "run"]

#: How to install the optional dependency.
INSTALL_HINT = 'pip install "fimrs[dask]"'

#: Seconds to wait for a scheduler given by its address.
CONNECT_TIMEOUT = 30.0


class MissingDependency(ImportError):
    """An optional dependency that a requested feature needs is not installed."""


def import_distributed() -> Any:
    """The ``distributed`` module, or a :class:`MissingDependency` that says how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise MissingDependency(
            "running on a Dask scheduler needs dask.distributed, which is not installed; "
            f"install it with: {INSTALL_HINT}"
        ) from exc
    return distributed


@contextlib.contextmanager
def connected(client: Client | str) -> Iterator[Client]:
    """The given client, or a client of the scheduler at the given address (closed after).

    Raises
    ------
    MissingDependency
        ``distributed`` is not installed.
    fimrs.FimrsError
        ``client`` is neither a ``distributed.Client`` nor an address.
    OSError
        The scheduler at the address cannot be reached.
    """
    dist = import_distributed()
    if isinstance(client, dist.Client):
        yield client
        return
    if not isinstance(client, str) or not client.strip():
        raise fail("client", "a dask.distributed.Client or a scheduler address", repr(client))
    try:
        own = dist.Client(client, set_as_default=False, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise OSError(f"cannot connect to the Dask scheduler at {client}: {exc}") from None
    try:
        yield own
    finally:
        own.close()


def run(
    jobs: Sequence[Any],
    client: Client,
    fn: Callable[[Any], dict[str, Any]],
    finished: Callable[[dict[str, Any]], None],
) -> None:
    """Run ``fn(job)`` for every job on the cluster, handing each result to ``finished`` as
    it arrives; on any exception the pending tasks are cancelled before it propagates.

    The client need not be the default one (``as_completed`` is given its event loop)."""
    dist = import_distributed()
    futures = [client.submit(fn, job, pure=False) for job in jobs]
    try:
        for fut in dist.as_completed(futures, loop=client.loop):
            finished(fut.result())
    except BaseException:
        client.cancel(futures)
        raise
