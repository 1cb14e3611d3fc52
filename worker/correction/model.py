"""The trained correction model: the GP prior, the energy weights and how it was trained."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from mocap_common.model_io import load_bundle, save_bundle
from worker.correction.corrector import CorrectorSettings, EnergyWeights, PostureCorrector
from worker.correction.errors import CorrectionModelError
from worker.correction.gp import SparseGPPrior
from worker.correction.reliability import ReliabilityConfig

MODEL_FORMAT = "mocap-correction-model"
MODEL_VERSION = 2


@dataclass
class CorrectionModel:
    """Everything a corrector needs, saved as one versioned ``.npz`` bundle.

    Attributes
    ----------
    prior : SparseGPPrior
    weights : EnergyWeights
    reliability : ReliabilityConfig
    training : dict
        What it was trained on (sources, split, cameras, pair counts, validation scores).
    """

    prior: SparseGPPrior
    weights: EnergyWeights = field(default_factory=EnergyWeights)
    reliability: ReliabilityConfig = field(default_factory=ReliabilityConfig)
    training: dict[str, Any] = field(default_factory=dict)

    def corrector(
        self, weights: EnergyWeights | None = None, settings: CorrectorSettings | None = None
    ) -> PostureCorrector:
        """A fresh stateful corrector (one per stream).

        ``settings.unswap_legs=None`` (the default) becomes :meth:`knows_leg_swaps`.
        """
        settings = settings or CorrectorSettings()
        if settings.unswap_legs is None:
            settings = replace(settings, unswap_legs=self.knows_leg_swaps())
        return PostureCorrector(self.prior, weights or self.weights, self.reliability, settings)

    def knows_leg_swaps(self) -> bool:
        """Whether the prior was trained on pairs with simulated leg swaps (the ``leg-swap``
        noise family): only then can it score a swapped leg set as unlikely."""
        return "leg-swap" in (self.training.get("trained_families") or ())

    def save(self, path: str | Path) -> Path:
        meta = {
            "params": self.prior.get_params(),
            "weights": self.weights.as_dict(),
            "reliability": asdict(self.reliability),
            "training": self.training,
        }
        return save_bundle(
            path, fmt=MODEL_FORMAT, version=MODEL_VERSION, meta=meta, arrays=self.prior.to_arrays()
        )

    @classmethod
    def load(cls, path: str | Path) -> CorrectionModel:
        """Read a model bundle; anything else is a :class:`CorrectionModelError`."""
        try:
            meta, arrays = load_bundle(path, fmt=MODEL_FORMAT, version=MODEL_VERSION)
            prior = SparseGPPrior.from_arrays(meta["params"], arrays)
            weights = EnergyWeights(**meta["weights"])
            reliability = ReliabilityConfig(**meta["reliability"])
        except (ValueError, KeyError, TypeError) as exc:
            raise CorrectionModelError(f"{path}: cannot load the correction model ({exc})") from exc
        return cls(prior, weights, reliability, dict(meta.get("training", {})))
