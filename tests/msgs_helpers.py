"""Helpers shared by the tests of fps_msgs_py (importable: tests/ is on sys.path under pytest)."""

import numpy as np


def random_records(dtype, n, seed=0):
    """``n`` seeded random rows of the structured ``dtype``, integers over each type's whole range."""
    rng = np.random.default_rng(seed)
    dtype = np.dtype(dtype)
    out = np.empty(n, dtype=dtype)
    for name in dtype.names:
        field = dtype.fields[name][0]
        base, shape = field.base, (n, *field.shape)
        if base.kind == "b":
            out[name] = rng.integers(0, 2, shape).astype(bool)
        elif base.kind in "iu":
            info = np.iinfo(base)
            out[name] = rng.integers(info.min, info.max, shape, dtype=base.newbyteorder("="), endpoint=True)
        else:
            out[name] = rng.normal(0, 1e3, shape).astype(base)
    return out


def assert_records_equal(actual, expected):
    """Same dtype, same shape, every column equal (NaN == NaN)."""
    assert actual.dtype == expected.dtype, (actual.dtype, expected.dtype)
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    for name in expected.dtype.names:
        np.testing.assert_array_equal(actual[name], expected[name], err_msg=f"column {name}")
