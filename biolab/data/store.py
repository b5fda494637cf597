"""Datasets on disk: zarr v3 groups, chunked along their first axis, resumable.

Every kind of dataset has a :class:`Layout` (its format name, arrays and the attrs a resumed run
must match); the functions here write any of them. :data:`FOVEATION` is the vision DNNs' set,
``biolab.data.motor.LAYOUT`` the motor DNNs'.

Format ``biolab.foveation/1`` (the contract read by :mod:`biolab.train`)
-----------------------------------------------------------------------
``onv``           (n, 2, F) float16, eye axis 0 = left, 1 = right, F = 3 N channel-major
                  (:class:`biolab.render.OpticNerve`), Blosc-lz4 without shuffle.
``label``         (n, 2, 2) float32, per eye (Δθ, Δφ) degrees (see :mod:`biolab.data.targets`).
``target``        (n, 3) float32 sphere centre in the head frame, metres.
``radius``        (n,) float32 sphere radius, metres.
``gaze``          (n, 2, 2) float32 per-eye initial gaze (θ, φ), degrees.
``eccentricity``  (n, 2) float32 per-eye initial angle between gaze and target, degrees.

Every array is chunked by ``attrs["chunk"]`` rows (pairs here). Only rows below ``attrs["n"]`` are valid:
a chunk's arrays are written first, ``n`` is raised after (zarr 3 writes every file, the group's
``zarr.json`` included, to a temporary name and renames it), so a run killed at any instant
leaves ``n`` at the last complete chunk.
"""

from __future__ import annotations

import hashlib
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import BiolabError

FORMAT = "biolab.foveation/1"
LABEL_DEFINITION = ("per eye (dtheta, dphi) = gaze angles (biolab.eye.gaze_angles) of the sphere's centre "
                    "seen from that eye, minus the eye's current (theta, phi); dtheta wrapped into "
                    "(-180, 180]; rotating the eye by it foveates the centre")
#: name: (trailing shape given F, dtype)
ARRAYS = {
    "onv": (lambda f: (2, f), "float16"),
    "label": (lambda f: (2, 2), "float32"),
    "target": (lambda f: (3,), "float32"),
    "radius": (lambda f: (), "float32"),
    "gaze": (lambda f: (2, 2), "float32"),
    "eccentricity": (lambda f: (2,), "float32"),
}
#: attrs that must match for a run to resume (or extend) an existing dataset.
IDENTITY = ("format", "features", "chunk", "batch", "layout", "layout_params", "seeds", "scene",
            "scene_sha256", "variant", "spp", "ranges")


@dataclass(frozen=True)
class Layout:
    """What one kind of dataset holds.

    Attributes
    ----------
    format:
        The ``attrs["format"]`` name (``kind/version``).
    arrays:
        name → (trailing shape as a function of ``attrs["features"]``, dtype).
    identity:
        attrs that must match for a run to resume (or extend) an existing dataset.
    compressed:
        The large array compressed with Blosc-lz4 (the others use zarr's default codec).
    make:
        The command that makes one (for error messages).
    legacy:
        identity attrs that datasets made before they existed lack, and the value those had, so
        that such datasets still resume and extend.
    merge_latest:
        ``attrs["features"]`` keys in which datasets may differ and still :func:`merge`, the
        merged dataset taking the largest (the motor data's ``hold_step``: the hold of every
        trial has begun by the latest plan's end).
    """

    format: str
    arrays: dict[str, tuple[Callable, str]]
    identity: tuple[str, ...]
    compressed: str | None = None
    make: str = "biolab synth"
    legacy: dict = field(default_factory=dict)
    merge_latest: tuple[str, ...] = ()

    @property
    def first(self) -> str:
        """The array whose length counts the rows."""
        return next(iter(self.arrays))


FOVEATION = Layout(FORMAT, ARRAYS, IDENTITY, compressed="onv", make="biolab synth foveation --n N -o")


def code_version() -> str:
    """biolab's version and, in a git checkout, the commit (``+dirty`` with local changes)."""
    from .. import __version__

    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=here, capture_output=True,
                                text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"{__version__}+{commit}" if commit else __version__


def file_sha256(path) -> str:
    """The sha256 hex digest of a file's bytes (what a run records of the files it used)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def scene_digest(scene) -> tuple[str, str]:
    """(name or path, sha256 of the XML) of a scene given by name or path.

    The body scene (``"body"``) has no XML: its digest is that of the body's and the bridge's
    defaults, which make it.
    """
    from ..resources import scene_path

    if scene == "body":
        import json
        from dataclasses import asdict

        from ..body.defaults import MYO_MODEL, BodyConfig
        from ..bridge.scene import DEFAULTS

        recipe = json.dumps([MYO_MODEL, asdict(BodyConfig()), DEFAULTS], sort_keys=True, default=str)
        return scene, hashlib.sha256(recipe.encode()).hexdigest()
    path = Path(scene)
    if not path.suffix and not path.exists():
        path = scene_path(str(scene))
    if not path.is_file():
        raise BiolabError(f"no scene file {str(scene)!r}; give an XML path or a bundled scene name")
    return str(scene), file_sha256(path)


def _compressor():
    from zarr.codecs import BloscCodec, BloscShuffle

    # Most photoreceptors see the black background (~87% zeros), which lz4 finds without any
    # shuffle: on real chunks of 128 pairs, no shuffle took 9.3 ms and 2,281 bytes a pair,
    # byte shuffle 17.8 ms / 2,264 B, bit shuffle 21.7 ms / 2,554 B. On 2 cores every ms the
    # writer thread compresses is taken from the render kernel.
    return BloscCodec(cname="lz4", clevel=5, shuffle=BloscShuffle.noshuffle)


def open_dataset(path, mode: str = "r", layout: Layout = FOVEATION):
    """Open a dataset's zarr group, checking its format.

    Raises
    ------
    BiolabError
        If ``path`` is not a dataset of ``layout`` (default ``biolab.foveation/1``).
    """
    import zarr

    try:
        group = zarr.open_group(str(path), mode=mode)
    except Exception as exc:  # zarr raises several types for a missing or foreign folder
        raise BiolabError(f"{path} is not a zarr dataset ({type(exc).__name__}); make one with "
                          f"'{layout.make} {path}'") from None
    if group.attrs.get("format") != layout.format:
        raise BiolabError(f"{path} is not a {layout.format} dataset (format {group.attrs.get('format')!r})")
    return group


def create_or_resume(path, n: int, attrs: dict, layout: Layout = FOVEATION):
    """The group at ``path`` ready to hold ``n`` rows; returns (group, rows already complete).

    A new folder gets the arrays of ``layout`` and ``attrs`` with ``n = 0``. An existing
    dataset must have been made with the same identity (``layout.identity``); its arrays grow
    to ``n`` rows if needed. Anything else at ``path`` is refused, never overwritten.
    """
    import zarr

    path = Path(path)
    if path.exists() and any(path.iterdir()):
        group = open_dataset(path, mode="r+", layout=layout)
        theirs = {**layout.legacy, **group.attrs}
        diff = [k for k in layout.identity if _canon(theirs.get(k)) != _canon(attrs.get(k))]
        if diff:
            k = diff[0]
            raise BiolabError(f"{path} holds a dataset made with {k}={theirs.get(k)!r}, not {attrs.get(k)!r}; "
                              f"run with the same options to resume, or choose another -o")
        if group[layout.first].shape[0] < n:
            for name in layout.arrays:
                arr = group[name]
                arr.resize((n, *arr.shape[1:]))
        return group, int(theirs["n"])
    if path.exists() and not path.is_dir():
        raise BiolabError(f"{path} is a file; give a new or empty folder for the dataset")
    group = zarr.open_group(str(path), mode="w-")
    chunk, f = attrs["chunk"], attrs["features"]
    for name, (shape, dtype) in layout.arrays.items():
        tail = shape(f)
        group.create_array(name, shape=(n, *tail), chunks=(chunk, *tail), dtype=dtype,
                           compressors=_compressor() if name == layout.compressed else "auto", fill_value=0)
    group.attrs.update({**attrs, "n": 0})
    return group, 0


def write_chunk(group, k: int, rows: dict) -> None:
    """Write chunk ``k``'s rows of every array in ``rows`` (chunk-aligned, so whole chunk files)."""
    import zarr

    start = k * int(group.attrs["chunk"])
    # Chunks are written whole and are never worth dropping as all fill value: skip zarr's scan
    # for that, which cost more CPU than the lz4 compression of an ONV chunk (17 of 31 ms).
    with zarr.config.set({"array.write_empty_chunks": True}):
        for name in rows:
            data = rows[name]
            group[name][start:start + len(data)] = data


def commit(group, n: int) -> None:
    """Declare rows ``< n`` complete (after their chunks are written)."""
    group.attrs["n"] = int(n)


def _canon(v):
    """Attrs compare as JSON does (tuples are lists)."""
    if isinstance(v, (list, tuple)):
        return [_canon(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _canon(x) for k, x in v.items()}
    if isinstance(v, np.generic):
        return v.item()
    return v


class ChunkWriter:
    """Writes and commits chunks in a background thread while the next one renders.

    ``put(k, rows, n)`` hands chunk ``k`` over (waiting while one is still being written) and
    the thread writes it, then commits ``n``; an error in the thread is raised by the next
    ``put`` or by ``close``. Killing the process mid-write loses at most the chunk in flight,
    which ``n`` does not cover yet.
    """

    def __init__(self, group, on_done=None):
        import queue
        import threading

        self.group, self.on_done, self.error = group, on_done, None
        self.queue = queue.Queue(maxsize=1)
        self.thread = threading.Thread(target=self._run, name="biolab-chunk-writer", daemon=True)
        self.thread.start()

    def _run(self):
        while (item := self.queue.get()) is not None:
            k, rows, n = item
            try:
                if self.error is None:
                    write_chunk(self.group, k, rows)
                    commit(self.group, n)
                    if self.on_done:
                        self.on_done(k, len(next(iter(rows.values()))))
            except BaseException as exc:  # re-raised in the caller's thread
                self.error = exc
            finally:
                self.queue.task_done()

    def _check(self):
        if self.error is not None:
            raise self.error

    def put(self, k: int, rows: dict, n: int) -> None:
        self._check()
        self.queue.put((k, rows, n))

    def close(self) -> None:
        """Wait for the chunk in flight, stop the thread, raise its error if any."""
        self.queue.put(None)
        self.thread.join()
        self._check()


def merge(sources, out, layout: Layout, progress: bool = True):
    """Write the rows of several datasets of ``layout`` one after another into a new one at ``out``
    (DAgger's aggregate: a network trained on every round's data, not the last round's alone).

    The sources must agree on the array shapes (``attrs["features"]``, less the layout's
    ``merge_latest`` keys, whose largest value the merged dataset takes) and, where they record
    it, the complex; the merged dataset takes the first source's other attrs, its chunk size, and
    lists every source (``attrs["sources"]``: path, rows, and its attrs less the bulky
    ``bridge``). Rows are copied a chunk at a time; the merged dataset is committed once, whole,
    so an interrupted merge leaves a dataset of 0 rows, which a rerun into a new folder replaces.
    """
    from tqdm.auto import tqdm

    groups = [open_dataset(p, layout=layout) for p in sources]
    if len(groups) < 2:
        raise BiolabError("merge: give at least two datasets to merge")
    first = dict(groups[0].attrs)

    def shapes(attrs) -> dict:
        f = attrs.get("features")
        return {"complex": attrs.get("complex"),
                "features": {k: v for k, v in f.items() if k not in layout.merge_latest} if isinstance(f, dict) else f}

    wanted = shapes(first)
    for p, g in zip(sources[1:], groups[1:]):
        for key, value in shapes(g.attrs).items():
            if _canon(value) != _canon(wanted[key]):
                raise BiolabError(f"merge: {p} has {key}={g.attrs.get(key)!r}, {sources[0]} {first.get(key)!r}; "
                                  "only datasets of the same complex and sizes merge")
    if layout.merge_latest:
        first["features"] = {**first["features"], **{k: max(g.attrs["features"][k] for g in groups)
                                                     for k in layout.merge_latest}}
    sizes = [int(g.attrs["n"]) for g in groups]
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise BiolabError(f"merge: {out} is not empty; give a new folder")
    listed = [{"path": str(Path(p).resolve()), "n": n, "attrs": {k: v for k, v in dict(g.attrs).items() if k != "bridge"}}
              for p, g, n in zip(sources, groups, sizes)]
    attrs = {**first, "sources": listed, "source": "merged"}
    group, _ = create_or_resume(out, sum(sizes), attrs, layout)
    chunk, row = int(first["chunk"]), 0
    bar = tqdm(total=sum(sizes), unit="row", desc="merge", disable=not progress)
    for g, n in zip(groups, sizes):
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            for name in layout.arrays:
                group[name][row:row + stop - start] = g[name][start:stop]
            row += stop - start
            bar.update(stop - start)
    bar.close()
    commit(group, row)
    return out
