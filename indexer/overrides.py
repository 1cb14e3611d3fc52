"""``NAME=VALUE`` overrides of the retrieval models' parameters, for measured ablations.

``mocap index build --param NAME=VALUE`` and ``mocap eval retrieval --param NAME=VALUE`` take
them, so that each step of the default (docs/retrieval.md, "Kinect as the query device") can be
switched off and measured alone, from a command, e.g. ``--param velocity_cap_cm=null``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from indexer.encoder import PyramidEncoder
from indexer.engine import RankingParams
from indexer.sequences import SequenceEncoder
from mocap_common.name_values import parse_name_values as parse_overrides

__all__ = ["ABLATION_PARAMS", "BUILD_PARAMS", "build_models", "parse_overrides"]

FEATURE_PARAMS = (
    "velocity_frame",
    "velocity_smooth_s",
    "velocity_cap_cm",
    "velocity_saturation_cm_s",
    "joint_velocity_s",
    "joint_velocity_cap_cm",
    "stance_centring",
)
"""The per-frame feature parameters (:class:`indexer.features.FrameFeatures`)."""
SUBSEQUENCE_PARAMS = (
    "subsequence_ratio",
    "subsequence_hop_s",
    "subsequence_reduce",
    "subsequence_most",
)
ABLATION_PARAMS = (*FEATURE_PARAMS, "subsequence_ratio", "subsequence_reduce", "subsequence_most")
"""What ``mocap eval retrieval --param`` may change (fields of ``EvalSettings``)."""
_SEQUENCE = frozenset(SequenceEncoder().get_params())
_PYRAMID = frozenset(PyramidEncoder().get_params())
_RANKING = frozenset(f.name for f in dataclasses.fields(RankingParams))
BUILD_PARAMS = tuple(sorted(_SEQUENCE | _PYRAMID | _RANKING))
"""What ``mocap index build --param`` may change: any encoder or ranking parameter."""


def build_models(
    overrides: Mapping[str, Any], *, progress: bool = True
) -> tuple[SequenceEncoder, PyramidEncoder, RankingParams]:
    """Unfitted encoders and ranking parameters with ``overrides`` applied; a name both
    encoders have (the feature parameters) goes to both.

    Raises
    ------
    ValueError
        A name none of them has, or a value they refuse.
    """
    unknown = set(overrides) - (_SEQUENCE | _PYRAMID | _RANKING)
    if unknown:
        raise ValueError(f"unknown parameters: {', '.join(sorted(unknown))}")
    sequences = SequenceEncoder(**{k: v for k, v in overrides.items() if k in _SEQUENCE})
    pyramid = PyramidEncoder(
        **{k: v for k, v in overrides.items() if k in _PYRAMID and k != "progress"},
        progress=progress,
    )
    ranking = RankingParams(**{k: v for k, v in overrides.items() if k in _RANKING})
    # a bad value (an unknown velocity frame, say) fails here, before hours of building
    sequences.features.validate()
    pyramid.features.validate()
    ranking.subsequence(15.0)
    return sequences, pyramid, ranking
