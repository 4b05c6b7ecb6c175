"""CSV and JSON files of the study: column-wise CSV reads with line-accurate errors, CSV and strict JSON writes.

Reads take numpy's C parser (`np.loadtxt`) for speed — a 400 k-row predictions.csv loads in seconds — and fall
back to the `csv` module, row by row, only to name the line of a value that does not parse.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from services.study.tables import DatasetError, Where

_LOADTXT_DTYPES = {"str": object, "int": np.int64, "float": np.float64}
_DTYPES = {"str": np.str_, "int": np.int64, "float": np.float64}
_KIND_WORDS = {"int": "an integer", "float": "a number"}


def read_columns(path: Path, kinds: Mapping[str, str], optional: Iterable[str] = ()) -> tuple[dict, Where]:
    """The columns named in `kinds` ("str", "int" or "float") of a CSV file with a header, and a `where(i)`
    that names the file line of data row i. Extra columns are ignored; a missing `optional` one is left out."""
    name = path.name
    header = _header(path)
    optional = set(optional)
    missing = [c for c in kinds if c not in header and c not in optional]
    if missing:
        raise DatasetError(
            f"{name} line 1: missing column(s) {', '.join(missing)}; the header must name {', '.join(kinds)}"
        )
    wanted = [c for c in kinds if c in header]
    # every column is parsed (unwanted ones as text) so that a row with the wrong number of fields fails
    dtype = [(f"c{j}", _LOADTXT_DTYPES[kinds.get(h, "str")]) for j, h in enumerate(header)]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data" for a header-only file
            data = np.loadtxt(
                path, delimiter=",", skiprows=1, dtype=dtype, quotechar='"', comments=None, ndmin=1, encoding="utf-8"
            )
        columns = {c: _typed(data[f"c{header.index(c)}"], kinds[c]) for c in wanted}
    except ValueError:
        columns = _read_slowly(path, header, {c: kinds[c] for c in wanted})
    return columns, _locator(path)


def _header(path: Path) -> list[str]:
    with path.open(newline="", encoding="utf-8-sig") as f:
        first = next(csv.reader(f), None)
    if not first:
        raise DatasetError(f"{path.name} line 1: empty file, expected a header line")
    header = [h.strip() for h in first]
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        raise DatasetError(f"{path.name} line 1: column(s) {', '.join(repeated)} appear more than once")
    return header


def _typed(values: np.ndarray, kind: str) -> np.ndarray:
    return values.astype(np.str_) if kind == "str" else values


def _data_rows(path: Path) -> Iterable[tuple[int, list[str]]]:
    with path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        next(reader, None)
        for row in reader:
            if row:
                yield reader.line_num, row


def _read_slowly(path: Path, header: list[str], kinds: Mapping[str, str]) -> dict[str, np.ndarray]:
    index = {c: header.index(c) for c in kinds}
    values: dict[str, list] = {c: [] for c in kinds}
    for line, row in _data_rows(path):
        if len(row) != len(header):
            raise DatasetError(f"{path.name} line {line}: {len(row)} fields, the header has {len(header)}")
        for c, kind in kinds.items():
            text = row[index[c]]
            try:
                values[c].append(text if kind == "str" else (int(text) if kind == "int" else float(text)))
            except ValueError:
                raise DatasetError(f"{path.name} line {line}: {c} {text!r} is not {_KIND_WORDS[kind]}") from None
    return {c: np.asarray(v, dtype=_DTYPES[kinds[c]]) for c, v in values.items()}


def _locator(path: Path) -> Where:
    lines: list[int] = []

    def where(i: int) -> str:
        if not lines:
            lines.extend(line for line, _ in _data_rows(path))
        return f"{path.name} line {lines[i]}"

    return where


def write_columns(path: Path, columns: Mapping[str, np.ndarray]) -> Path:
    """Writes equal-length columns as CSV: floats in shortest round-trip form, strings quoted where needed."""
    texts = [_texts(np.asarray(col)) for col in columns.values()]
    header = ",".join(_quoted(str(c)) for c in columns)
    body = "".join(line + "\n" for line in map(",".join, zip(*texts, strict=True)))
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        f.write(header + "\n" + body)
    return path


def write_rows(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Writes a small CSV from rows; NaN and None as empty fields."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        for row in rows:
            writer.writerow(["" if v is None or (isinstance(v, float) and math.isnan(v)) else v for v in row])
    return path


def _texts(col: np.ndarray) -> list[str]:
    if col.dtype.kind == "f":
        return list(map(repr, col.tolist()))
    values = list(map(str, col.tolist()))
    if col.dtype.kind == "U":
        return [_quoted(v) for v in values]
    return values


def _quoted(text: str) -> str:
    if any(ch in text for ch in ',"\n\r') or text != text.strip():
        return '"' + text.replace('"', '""') + '"'
    return text


def jsonable(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays as Python ones, NaN and ±inf as null, keys as strings."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def write_json(path: Path, value: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(value), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path
