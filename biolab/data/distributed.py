"""Sharding a synthesis over a Ray cluster: one actor per CPU, chunks as tasks.

Each actor builds its chunk maker once (a renderer and its kernel, or a body and its teacher)
and makes whole chunks; the driver writes them as they arrive and commits only the contiguous
prefix. Chunks depend only on ``(seed, k)``, so the dataset equals a single-process one.

A chunk maker comes from a *factory*: a picklable callable without arguments (a module-level
function bound with :func:`functools.partial`) that returns ``make(k, rows) -> arrays``. The
factory runs inside the actor, so nothing heavy crosses the wire but the chunks.
"""

from __future__ import annotations

from collections import deque

from ..errors import BiolabError, check_range


def _init(address: str):
    try:
        import ray
    except ImportError:  # pragma: no cover - ray is a dependency
        raise BiolabError("--ray needs the 'ray' package: pip install ray") from None
    if ray.is_initialized():
        return ray
    try:
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    except Exception as exc:
        raise BiolabError(f"cannot start or reach Ray at {address!r}: {str(exc).splitlines()[0] if str(exc) else exc}") from None
    return ray


class _Worker:
    """A Ray actor holding one chunk maker, on one CPU."""

    def __init__(self, factory):
        import torch
        from threadpoolctl import threadpool_limits

        # The actor has one CPU: library worker threads would only compete with the other actors.
        self._limits = threadpool_limits(1)
        torch.set_num_threads(1)
        self.make = factory()

    def chunk(self, k: int, rows: int):
        return k, self.make(k, rows)


def check_workers(workers: int | None) -> int | None:
    """``workers`` if it is a valid actor count or None (the cluster's CPUs); else a one-line error."""
    return None if workers is None else check_range("synth", "workers", workers, 1, 1 << 16, integer=True)


def _actors(ray, factory, workers: int | None):
    if workers is None:
        workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
    cls = ray.remote(num_cpus=1)(_Worker)
    return [cls.remote(factory) for _ in range(workers)]


def features_of(cfg) -> int:
    """Values per ONV of a foveation ``cfg``'s retina (made here: no Ray needed)."""
    from ..eye import Binocular
    from ..backend import is_spectral, use_variant

    use_variant(cfg.variant)
    left, _ = Binocular(layout=cfg.layout, layout_params=dict(cfg.layout_params), seed=cfg.retina_seed)
    return left.retina.n * (1 if is_spectral() else 3)


def run_chunks(factory, chunks: list[int], rows: dict, address: str = "local", workers: int | None = None):
    """Yield ``(k, arrays)`` for every chunk in ``chunks``, in completion order.

    Parameters
    ----------
    factory:
        Builds the chunk maker in each actor (module docstring).
    chunks, rows:
        The chunk indices to make and the number of rows of each.
    address:
        ``"local"`` (start Ray here) or a cluster address.
    workers:
        Actors (default: the cluster's CPUs); at most two chunks wait per actor, which bounds
        the driver's memory.
    """
    ray = _init(address)
    actors = _actors(ray, factory, workers)
    todo = deque(chunks)
    pending = {}
    try:
        for _ in range(2):
            for a in actors:
                if todo:
                    k = todo.popleft()
                    pending[a.chunk.remote(k, rows[k])] = a
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            actor = pending.pop(ready[0])
            k, data = ray.get(ready[0])
            if todo:
                nk = todo.popleft()
                pending[actor.chunk.remote(nk, rows[nk])] = actor
            yield k, data
    finally:
        for a in actors:
            ray.kill(a)


def write_chunks(writer, factory, first: int, n: int, chunk: int, address: str = "local",
                 workers: int | None = None) -> None:
    """Make chunks ``first, first + 1, …`` of an ``n``-row dataset over Ray and hand each to
    ``writer`` (a :class:`~biolab.data.store.ChunkWriter`) as it arrives, committing the rows of
    the contiguous prefix of chunks that have arrived."""
    chunks = list(range(first, -(-n // chunk)))
    rows = {k: min(chunk, n - k * chunk) for k in chunks}
    committed, arrived = first, set()
    for k, data in run_chunks(factory, chunks, rows, address, workers):
        arrived.add(k)
        while committed in arrived:
            committed += 1
        writer.put(k, data, min(n, committed * chunk))
