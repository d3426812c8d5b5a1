"""Bit-exact comparison of core values (tests of C == Python and of determinism)."""

from __future__ import annotations

import struct

import numpy as np


def bits(v):
    """A value with every float as its 8 bytes (NaN payloads and -0.0 included): arrays as
    (dtype, shape, bytes), tuples element by element, anything else as (type name, value)."""
    if isinstance(v, float):
        return struct.pack("<d", v)
    if isinstance(v, np.ndarray):
        return (v.dtype.str, v.shape, v.tobytes())
    if isinstance(v, tuple):
        return tuple(bits(x) for x in v)
    return (type(v).__name__, v)
