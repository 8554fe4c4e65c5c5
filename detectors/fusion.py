"""Late fusion of expert outputs (paper eq. 8) and a registry of fusion rules.

A rule maps this tick's expert outputs (by name, in tie order) to ``(anomaly, confidence,
deciding expert)``. Rules are looked up by name with :func:`get_fusion`, so a scenario file can
pick one with ``fusion: weighted``; :func:`register_fusion` adds a new one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from detectors.contracts import ExpertOutput

FusionRule = Callable[[Mapping[str, ExpertOutput], Sequence[str]], tuple[bool, float, str]]

_REGISTRY: dict[str, FusionRule] = {}


def register_fusion(name: str) -> Callable[[FusionRule], FusionRule]:
    """Decorator registering a fusion rule under ``name``."""

    def deco(fn: FusionRule) -> FusionRule:
        if name in _REGISTRY:
            raise ValueError(f"fusion rule {name!r} is already registered")
        _REGISTRY[name] = fn
        return fn

    return deco


def fusion_names() -> tuple[str, ...]:
    """Names of the registered fusion rules."""
    return tuple(_REGISTRY)


def get_fusion(name: str) -> FusionRule:
    """The fusion rule called ``name``.

    Raises:
        ValueError: Unknown name; the message lists the valid ones.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(
            f"unknown fusion rule {name!r}; valid rules: {sorted(_REGISTRY)}"
        ) from None


@register_fusion("winner_takes_all")
def winner_takes_all(
    outputs: Mapping[str, ExpertOutput], order: Sequence[str]
) -> tuple[bool, float, str]:
    """Eq. 8 generalised to N experts: the most confident expert decides.

    Ties go to the expert earliest in ``order`` (the paper: VLM before GMR, i.e.
    ``P = P_VLM if C_VLM >= C_GMM``). An abstaining expert has confidence 0 and so only wins when
    every expert has confidence 0.

    Args:
        outputs: This tick's expert outputs by name.
        order: Every expert name, in tie-break priority.

    Returns:
        ``(anomaly, confidence, name of the deciding expert)``.
    """
    best = order[0]
    best_c = outputs[best].confidence
    for name in order[1:]:
        c = outputs[name].confidence
        if c > best_c:  # strict: an equal confidence keeps the earlier expert
            best, best_c = name, c
    return outputs[best].anomaly, best_c, best


@register_fusion("weighted")
def weighted_vote(
    outputs: Mapping[str, ExpertOutput], order: Sequence[str]
) -> tuple[bool, float, str]:
    """Confidence-weighted vote (not in the paper; for comparison with eq. 8).

    ``w = sum_{anomalous i} C_i / sum_i C_i``; anomaly iff ``w > 0.5``. At exactly 0.5 the side of
    the first expert in ``order`` wins (as in winner-takes-all). The reported confidence is the
    winning side's weight share, and the reported expert the most confident one on that side.
    When every expert abstains (all C = 0): no anomaly, confidence 0.
    """
    total = sum(outputs[n].confidence for n in order)
    if total <= 0.0:
        return False, 0.0, order[0]
    w_anom = sum(outputs[n].confidence for n in order if outputs[n].anomaly) / total
    if w_anom > 0.5:
        anomaly = True
    elif w_anom < 0.5:
        anomaly = False
    else:
        anomaly = outputs[order[0]].anomaly
    side = [n for n in order if outputs[n].anomaly == anomaly]
    best = side[0]
    for n in side[1:]:
        if outputs[n].confidence > outputs[best].confidence:
            best = n
    return anomaly, (w_anom if anomaly else 1.0 - w_anom), best


@register_fusion("gmr_alarm_first")
def gmr_alarm_first(
    outputs: Mapping[str, ExpertOutput], order: Sequence[str]
) -> tuple[bool, float, str]:
    """An alarm of the GMR expert decides; otherwise eq. 8 (not in the paper).

    The shipped pouring scenarios' rule (``scenarios/pouring/nominal.yaml``; box grasping
    keeps eq. 8, its file says why); :class:`Monitor`'s default stays eq. 8, the paper's.

    Why: the GMR judges the measured pose and wrist wrench, evidence of contact or of a wrong
    aim that a camera cannot refute, while eq. 8 compares two confidences that are not on one
    scale: a confident VLM "normal" outvotes the GMR's alarm until the GMR's epsilon has
    grown. On test episodes this rule prevents 15 of 15 harm-bound pushes
    (eq. 8: 11) and 17 of 20 subtle overshoots (eq. 8: 2, the VLM deciding only after the
    first drop). The VLM's alarms still need to win eq. 8, so its confident errors are
    filtered as eq. 8 filters them, and it alone still decides what the GMR cannot see
    (dripping).
    Without a ``gmr`` expert it is eq. 8.
    """
    gmr = outputs.get("gmr")
    if gmr is not None and gmr.anomaly and gmr.confidence > 0.0:
        return True, gmr.confidence, "gmr"
    return winner_takes_all(outputs, order)
