"""Reading a foveation dataset (the ``biolab.foveation/1`` zarr contract) chunk by chunk.

The contract (CONTRACTS.md, written by ``biolab synth foveation``): a zarr group with ``onv``
``(n, 2, F)`` float16 and ``label`` ``(n, 2, 2)`` float32 in degrees, both chunked along the first
axis; attrs ``format = "biolab.foveation/1"``, ``n`` (the rows that are complete and valid; a killed
run may have allocated more), ``chunk``, ``features`` (F) and ``eyes = ["left", "right"]``. Nothing
else is assumed.

Memory stays bounded however large the dataset: the reader decodes one zarr chunk at a time, and a
training epoch holds at most ``buffer_chunks`` decoded chunks plus one batch of leftovers
(:class:`ChunkStream`).

The validation split is chunk-aware so that both splits read the store front to back: within each
chunk a seeded permutation picks the validation rows, and the count per chunk follows the cumulative
rounding of ``val_fraction × row`` so the whole split holds exactly ``round(val_fraction × n)`` rows.
It depends on the seed and the chunk grid only (never on the number of processes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import BiolabError, check_range
from ..nets import PAPER_HIDDEN

FORMAT = "biolab.foveation/1"
EYES = ("left", "right")
#: The paper's validation share (0.1M of 1M pairs).
VAL_FRACTION = 0.1


def create(path, n: int, features: int, chunk: int, attrs: dict):
    """A new, empty dataset in the contract's layout: ``(group, onv, label)`` zarr handles.

    For derived and synthetic datasets (the writer of real foveation data is ``biolab synth``).
    ``attrs`` completes the contract's attrs (``format``, ``n``, ``chunk``, ``features``, ``eyes`` are set
    here).
    """
    import zarr
    from zarr.codecs import BloscCodec

    group = zarr.open_group(str(path), mode="w")
    codec = BloscCodec(cname="zstd", clevel=3, shuffle="bitshuffle")
    onv = group.create_array("onv", shape=(n, 2, features), chunks=(chunk, 2, features),
                             dtype="float16", compressors=codec)
    label = group.create_array("label", shape=(n, 2, 2), chunks=(chunk, 2, 2), dtype="float32",
                               compressors=codec)
    group.attrs.update({**attrs, "format": FORMAT, "n": int(n), "chunk": int(chunk),
                        "features": int(features), "eyes": list(EYES)})
    return group, onv, label


class ChunkedData:
    """The chunk grid and the chunk-aware split shared by every training dataset.

    Subclasses set ``path``, ``attrs``, ``n`` (complete rows: pairs, or trials), ``chunk``,
    ``num_features``, ``num_outputs``, ``samples_per_row`` (training samples a row gives),
    ``units``, ``outputs``, ``default_hidden`` and ``title``, and implement ``read_chunk``
    (inputs, labels, then any per-sample arrays the ``objective`` needs).
    ``shared_input_scale``: the inputs are one physical quantity (ONVs), standardised by one
    scale, not each by its own (``biolab.train.trainer._standardization``).
    """

    samples_per_row = 1
    shared_input_scale = False
    #: ``objective(prediction, label, *extra) → (B,)`` per-sample loss that replaces the MSE to
    #: the labels in training and validation, ``extra`` being what ``read_chunk`` gives after the
    #: labels; ``None``: MSE. ``bounded``: the outputs lie in (0, 1) (a logistic output);
    #: ``pace``: within one time step's reach of the activations the inputs end with
    #: (:class:`~biolab.nets.ScaledNet`'s ``pace``; ``None``: not paced); ``options``: the
    #: network's options recorded in the training configuration (a coordination DNN's).
    #: ``zero_output``: the default network starts with its output layer (and the labels' mean)
    #: at zero, its output at 0 whatever the input (a reflex's "no adjustment"). ``base_model``:
    #: the loaded model whose output the labels are relative to (a reflex's voluntary DNN).
    objective = None
    base_model = None
    bounded = False
    pace = None
    options = None
    zero_output = False

    def informative(self, x: np.ndarray) -> np.ndarray:
        """Which input rows can predict their labels (validation counts only those): all."""
        return np.ones(len(x), dtype=bool)

    def validation_figure(self, mean: float) -> float:
        """The validation figure from the mean over samples of the per-sample loss (the MSE's, or
        the ``objective``'s): that mean; a dataset whose loss is a transform of its figure (a log)
        maps it back."""
        return mean

    def perturb(self, arrays: tuple[np.ndarray, ...], rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        """A chunk's arrays (``read_chunk``'s) as the training stream feeds them: unchanged here;
        a dataset whose samples stay valid under some change of their inputs may draw one."""
        return arrays
    units = "deg"
    outputs = ("dtheta", "dphi")
    num_outputs = 2

    @property
    def num_chunks(self) -> int:
        return -(-self.n // self.chunk)

    def bounds(self, i: int) -> tuple[int, int]:
        """Rows ``[start, stop)`` of chunk ``i`` that are valid."""
        return i * self.chunk, min((i + 1) * self.chunk, self.n)

    def split(self, seed: int, val_fraction: float = VAL_FRACTION) -> "Split":
        """The chunk-aware train/validation split (see the module docstring)."""
        check_range("split", "val_fraction", val_fraction, 0.0, 0.5)
        train, val = [], []
        for i in range(self.num_chunks):
            start, stop = self.bounds(i)
            k = int(round(val_fraction * stop)) - int(round(val_fraction * start))
            perm = np.random.default_rng([int(seed), i]).permutation(stop - start)
            val.append(np.sort(perm[:k]))
            train.append(np.sort(perm[k:]))
        split = Split(train=train, val=val)
        if split.num_train < 1 or (val_fraction > 0 and split.num_val < 1):
            raise BiolabError(f"{self.path}: {self.n} rows are too few for a {val_fraction:.0%} "
                              "validation split; synthesise more")
        return split


class FoveationData(ChunkedData):
    """An opened foveation dataset: one eye's ONVs and labels, read by chunk.

    Parameters
    ----------
    path
        The dataset directory (a zarr v3 group).
    eye
        ``"left"`` or ``"right"``: which eye's ONVs and labels (``eye_index``: its position on
        the arrays' second axis).
    """

    def __init__(self, path, eye: str = "left"):
        import zarr

        self.path = Path(path)
        if eye not in EYES:
            raise BiolabError(f"eye {eye!r} is not one of {', '.join(EYES)}")
        if not self.path.is_dir():
            raise BiolabError(f"no dataset at {self.path}; make one with `biolab synth foveation -o DIR`")
        try:
            group = zarr.open_group(str(self.path), mode="r")
            attrs = dict(group.attrs)
        except Exception as e:  # zarr's own errors are long and deep; say what the user can do
            raise BiolabError(f"{self.path} is not a zarr dataset ({type(e).__name__}); "
                              "make one with `biolab synth foveation -o DIR`") from None
        if attrs.get("format") != FORMAT:
            raise BiolabError(f"{self.path} has format {attrs.get('format')!r}, expected {FORMAT!r}")
        for name in ("onv", "label"):
            if name not in group:
                raise BiolabError(f"{self.path} has no array {name!r}; the dataset is incomplete")
        self.attrs = attrs
        self.eye = eye
        self.eye_index = list(attrs.get("eyes", EYES)).index(eye)
        self._onv, self._label = group["onv"], group["label"]
        self.n = int(attrs["n"])
        self.chunk = int(attrs["chunk"])
        self.num_features = int(attrs["features"])
        if self._onv.shape[1:] != (2, self.num_features) or self._label.shape[1:] != (2, 2):
            raise BiolabError(f"{self.path}: onv {self._onv.shape} / label {self._label.shape} do not "
                              f"match (n, 2, {self.num_features}) / (n, 2, 2)")
        if self.n < 2 or self.n > min(self._onv.shape[0], self._label.shape[0]):
            raise BiolabError(f"{self.path}: attrs n={self.n} must be in [2, {self._onv.shape[0]}] "
                              "(at least two complete pairs)")

    default_hidden = PAPER_HIDDEN
    shared_input_scale = True

    def informative(self, x: np.ndarray) -> np.ndarray:
        """Rows whose ONV sees anything: an all-black retina cannot tell where the sphere is."""
        return (x != 0).any(axis=1)

    @property
    def title(self) -> str:
        return f"{self.eye} eye"

    def read_chunk(self, i: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """ONVs ``(m, F)`` float32 and labels ``(m, 2)`` float32 of chunk ``i``.

        Parameters
        ----------
        i
            Chunk index in ``[0, num_chunks)``.
        rows
            Optional indices within the chunk to keep (e.g. its training rows).
        """
        start, stop = self.bounds(i)
        onv = np.asarray(self._onv[start:stop, self.eye_index, :])
        label = np.asarray(self._label[start:stop, self.eye_index, :], dtype=np.float32)
        if rows is not None:
            onv, label = onv[rows], label[rows]
        return onv.astype(np.float32), label

    def __repr__(self) -> str:
        return (f"FoveationData({str(self.path)!r}, eye={self.eye!r}: {self.n:,} pairs, "
                f"{self.num_features} features, {self.num_chunks} chunks of {self.chunk})")


@dataclass(frozen=True)
class Split:
    """Per chunk, the sorted row indices (within the chunk) of each split."""

    train: list[np.ndarray]
    val: list[np.ndarray]

    @property
    def num_train(self) -> int:
        return int(sum(r.size for r in self.train))

    @property
    def num_val(self) -> int:
        return int(sum(r.size for r in self.val))


class ChunkStream:
    """Batches of one split, read chunk by chunk with bounded memory.

    Each epoch visits the chunks in a seeded order (shuffled for training), decodes up to
    ``buffer_chunks`` of them, shuffles their rows together and yields full batches; rows that do not
    fill a batch carry over to the next buffer, so only the epoch's last batch may be short. Every
    process of a data-parallel run builds the same stream and takes its own share of each batch.

    Parameters
    ----------
    data
        The opened dataset.
    rows
        Per chunk, the row indices to use (``Split.train`` or ``Split.val``).
    batch
        Global batch size.
    seed
        Seed of the chunk order and row shuffle (with the epoch number).
    shuffle
        ``False`` reads chunks and rows in order (validation).
    buffer_chunks
        How many decoded chunks to shuffle together; the memory bound.
    perturb
        Pass each chunk through the dataset's ``perturb`` (training), seeded by ``seed``, the
        epoch and the chunk.
    """

    def __init__(self, data: ChunkedData, rows: list[np.ndarray], batch: int, seed: int = 0,
                 shuffle: bool = True, buffer_chunks: int = 4, perturb: bool = False):
        self.data, self.rows, self.perturb = data, rows, perturb
        self.batch = check_range("training", "batch", batch, 1, None, integer=True)
        self.buffer_chunks = check_range("training", "buffer_chunks", buffer_chunks, 1, None, integer=True)
        self.seed, self.shuffle = int(seed), shuffle
        self.held = 0          # decoded chunks alive in the buffer right now
        self.max_held = 0      # the most ever alive at once: the memory bound, checked by the tests

    @property
    def num_rows(self) -> int:
        """Samples per epoch."""
        return int(sum(r.size for r in self.rows)) * self.data.samples_per_row

    def __len__(self) -> int:
        return -(-self.num_rows // self.batch)

    def _read(self, i: int, epoch: int) -> tuple[np.ndarray, ...]:
        arrays = self.data.read_chunk(i, self.rows[i])
        if self.perturb:
            arrays = self.data.perturb(arrays, np.random.default_rng([self.seed, int(epoch), i, 11]))
        return arrays

    def epoch(self, epoch: int = 0) -> Iterator[tuple[np.ndarray, ...]]:
        """Yield batches of one epoch: ``(inputs, labels)`` float32, plus whatever further
        per-sample arrays the dataset's ``read_chunk`` gives (a coordination DNN's objective)."""
        rng = np.random.default_rng([self.seed, int(epoch), 7])
        order = [i for i in range(len(self.rows)) if self.rows[i].size]
        if self.shuffle:
            order = list(rng.permutation(order))
        carry = None
        for g in range(0, len(order), self.buffer_chunks):
            parts = [] if carry is None else [carry]
            for i in order[g:g + self.buffer_chunks]:
                parts.append(self._read(int(i), epoch))
                self.held += 1
                self.max_held = max(self.max_held, self.held)
            arrays = [np.concatenate(a) for a in zip(*parts)]
            del parts
            if self.shuffle:
                perm = rng.permutation(len(arrays[0]))
                arrays = [a[perm] for a in arrays]
            rows = len(arrays[0])
            last = g + self.buffer_chunks >= len(order)
            full = rows if last else rows - rows % self.batch
            for s in range(0, full, self.batch):
                yield tuple(a[s:s + self.batch] for a in arrays)
            carry = None if last or full == rows else tuple(a[full:].copy() for a in arrays)
            del arrays
            self.held = 0
