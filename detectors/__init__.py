"""Multimodal anomaly detection with a mixture of experts (GMR + ConditionNET-style VLM).

Notation and equations follow the paper's Methodology, eqs. 1-8 (``docs/design.md``):
the GMR expert (:mod:`detectors.gmr`, :mod:`detectors.gmr_expert`), the VLM expert
(:mod:`detectors.vlm_model`, :mod:`detectors.vlm_train`, :mod:`detectors.vlm`), the fusion rules
(:mod:`detectors.fusion`), the majority filter (:mod:`detectors.filters`), the :class:`Monitor`
and the evaluation metrics (:mod:`detectors.metrics`). Imports numpy, scikit-learn, torch and
opencv only.
"""

from detectors import metrics
from detectors.contracts import Decision, ExpertOutput, Observation
from detectors.filters import MajorityFilter, majority_filter, majority_filter_per_skill
from detectors.fusion import fusion_names, get_fusion, register_fusion
from detectors.gmr import GMRModel, GMRSpec, fit_gmr
from detectors.gmr_expert import GMRExpert
from detectors.io import FormatVersionError, ModelFileError, load_gmr_expert, save_gmr_expert
from detectors.monitor import Expert, Monitor
from detectors.vlm import ExpectedStates, VLMExpert
from detectors.vlm_model import CLASS_NAMES, VLMModel
from detectors.vlm_train import VLMTrainConfig, train_vlm

__all__ = [
    "CLASS_NAMES",
    "Decision",
    "ExpectedStates",
    "Expert",
    "ExpertOutput",
    "FormatVersionError",
    "GMRExpert",
    "GMRModel",
    "GMRSpec",
    "MajorityFilter",
    "ModelFileError",
    "Monitor",
    "Observation",
    "VLMExpert",
    "VLMModel",
    "VLMTrainConfig",
    "fit_gmr",
    "fusion_names",
    "get_fusion",
    "load_gmr_expert",
    "majority_filter",
    "majority_filter_per_skill",
    "metrics",
    "register_fusion",
    "save_gmr_expert",
    "train_vlm",
]
