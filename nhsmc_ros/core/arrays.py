"""The array types of the core's signatures."""

from __future__ import annotations

from typing import Sequence, Union

import numpy as np

Array = np.ndarray
Vector = Union[np.ndarray, Sequence[float]]
"""A vector argument: an array or a plain sequence of floats (the nodes' decoded values)."""
