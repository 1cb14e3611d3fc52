"""The names of the ranking methods (``--method``, the API's ``method``); see :mod:`indexer.engine`.

A module of its own so that the wire schemas can name them without importing the engine.
"""

from __future__ import annotations

from typing import Literal, get_args

Method = Literal["embed+band-dtw", "band-dtw", "stpm", "stpm+band-dtw", "bag-of-codes"]
METHODS: tuple[Method, ...] = get_args(Method)
DEFAULT_METHOD: Method = "embed+band-dtw"
