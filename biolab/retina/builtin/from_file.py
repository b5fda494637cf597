"""Measured photoreceptor positions from a file (``file`` layout) and writing layouts out.

Formats
-------
``.csv``
    a header line and columns ``x_mm,y_mm`` and optionally ``class`` (``L``, ``M``, ``S``,
    ``rod`` or their codes 0-3); positions in mm on the flattened retina.
``.npy``
    an (N, 2) array of ``x_mm, y_mm``, or (N, 3) whose third column is the class code.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ...errors import BiolabError
from ..layout import CLASSES
from ..registry import register_layout


@register_layout("file")
def from_file(path: str = ""):
    """Photoreceptors read from ``path`` (CSV or NPY, see the module docstring)."""
    if not path:
        raise BiolabError("layout 'file' needs path=FILE (a .csv or .npy of x_mm, y_mm[, class])")
    p = Path(path)
    if not p.is_file():
        raise BiolabError(f"layout 'file': no such file {str(p)!r}")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            data = np.load(p, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise BiolabError(f"layout 'file': {p} is not a readable .npy array ({exc})") from None
        if not isinstance(data, np.ndarray) or data.ndim != 2 or data.shape[1] not in (2, 3):
            shape = getattr(data, "shape", "an archive")
            raise BiolabError(f"layout 'file': {p} holds shape {shape}; expected (N, 2) or (N, 3)")
        if not np.issubdtype(data.dtype, np.number):
            raise BiolabError(f"layout 'file': {p} holds {data.dtype} values; expected numbers")
        # The class column stays as stored, so that RetinaLayout refuses codes like 1.5.
        classes = data[:, 2] if data.shape[1] == 3 else None
        return {"xy": data[:, :2].astype(float), "classes": classes}
    if suffix == ".csv":
        return _read_csv(p)
    raise BiolabError(f"layout 'file': {p} has suffix {p.suffix!r}; use .csv or .npy")


def _read_csv(p: Path):
    try:
        with open(p, newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            rows = list(reader)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise BiolabError(f"layout 'file': {p} is not a readable CSV file ({exc})") from None
    if not {"x_mm", "y_mm"} <= set(header):
        raise BiolabError(f"layout 'file': {p} needs a header with columns x_mm,y_mm[,class]")
    if not rows:
        raise BiolabError(f"layout 'file': {p} has a header but no photoreceptors")
    try:
        xy = np.array([[float(r["x_mm"]), float(r["y_mm"])] for r in rows])
    except (ValueError, TypeError) as exc:  # TypeError: a short row leaves a field None
        raise BiolabError(f"layout 'file': {p} has a missing or non-numeric position ({exc})") from None
    if "class" not in header:
        return xy
    codes = {c: i for i, c in enumerate(CLASSES)} | {str(i): i for i in range(len(CLASSES))}
    try:
        classes = np.array([codes[(r["class"] or "").strip()] for r in rows])
    except KeyError as exc:
        raise BiolabError(f"layout 'file': {p} has class {exc.args[0]!r}; allowed: "
                          f"{', '.join(CLASSES)} or 0-{len(CLASSES) - 1}") from None
    return {"xy": xy, "classes": classes}


def write_positions(path, layout) -> None:
    """Write ``layout`` to ``path`` (.csv or .npy) in the format the ``file`` layout reads."""
    p = Path(path)
    if p.suffix.lower() == ".npy":
        data = layout.xy if layout.classes is None else np.column_stack([layout.xy, layout.classes])
        np.save(p, data)
    elif p.suffix.lower() == ".csv":
        with open(p, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["x_mm", "y_mm"] + ([] if layout.classes is None else ["class"]))
            names = layout.class_names()
            for i, (x, y) in enumerate(layout.xy):
                w.writerow([repr(float(x)), repr(float(y))] + ([] if names is None else [names[i]]))
    else:
        raise BiolabError(f"cannot write a layout to {str(p)!r}: use a .csv or .npy file name")
