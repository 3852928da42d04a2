"""Parquet tables as Hugging Face ``datasets`` and pandas write them, written with pyarrow alone.

LeRobot reads frame tables through ``datasets``, which takes column types from the ``huggingface`` schema
metadata; task tables through pandas, which rebuilds the index from the ``pandas`` metadata. This module
writes both kinds of metadata so the tables load as if those libraries had written them: vectors as
fixed-size lists (``Sequence(length=D)`` in datasets 3, ``List(length=D)`` in datasets 4), scalars as plain
columns, an index of strings restored as the DataFrame index.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

# How the ``datasets`` release a format's loader uses names a fixed-length vector feature.
SEQUENCE_TYPE = {"datasets3": "Sequence", "datasets4": "List"}


def column(values: np.ndarray) -> pa.Array:
    """An arrow column of ``values``: scalars ``[N]`` as plain, vectors ``[N, D]`` as fixed-size lists."""
    if values.ndim == 1:
        return pa.array(values)
    flat = pa.array(np.ascontiguousarray(values).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])


def hf_feature(values: np.ndarray, style: str) -> dict:
    """The ``datasets`` feature (as serialised in the schema metadata) of a column made by ``column``."""
    value = {"dtype": str(values.dtype), "_type": "Value"}
    if values.ndim == 1:
        return value
    if style == "datasets3":
        return {"feature": value, "length": int(values.shape[1]), "_type": "Sequence"}
    return {"feature": value, "length": int(values.shape[1]), "_type": "List"}


def frame_table(columns: Mapping[str, np.ndarray], style: str) -> pa.Table:
    """A table of ``columns`` with the ``huggingface`` metadata of ``datasets`` (``style`` datasets3|4)."""
    arrays = {name: column(values) for name, values in columns.items()}
    table = pa.table(arrays)
    features = {name: hf_feature(values, style) for name, values in columns.items()}
    metadata = {b"huggingface": json.dumps({"info": {"features": features}}).encode()}
    return table.replace_schema_metadata(metadata)


def write_table(table: pa.Table, path: str | os.PathLike) -> None:
    """Writes ``table`` as LeRobot does (snappy, dictionary encoding)."""
    pq.write_table(table, str(path), compression="snappy", use_dictionary=True)


def indexed_table(index: list[str], columns: Mapping[str, np.ndarray]) -> pa.Table:
    """A table that pandas reads back as a DataFrame of ``columns`` indexed by the strings ``index``.

    The unnamed index is stored as pandas stores it, in a column ``__index_level_0__`` named in the
    ``pandas`` schema metadata.
    """
    arrays = {name: pa.array(values) for name, values in columns.items()}
    arrays["__index_level_0__"] = pa.array(index, type=pa.string())
    table = pa.table(arrays)

    def described(name: str, field_name: str | None, arr: pa.Array) -> dict:
        pandas_type = "unicode" if pa.types.is_string(arr.type) else str(arr.type)
        numpy_type = "object" if pa.types.is_string(arr.type) else str(arr.type)
        return {"name": name, "field_name": field_name, "pandas_type": pandas_type, "numpy_type": numpy_type,
                "metadata": None}

    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [
            {"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
             "metadata": {"encoding": "UTF-8"}}
        ],
        "columns": [described(name, name, arrays[name]) for name in columns]
        + [described(None, "__index_level_0__", arrays["__index_level_0__"])],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
