"""``moe-demo eval TASK``: the paper's Table I on a held-out evaluation set.

The evaluation set runs the task's scenarios open loop (policy ``none``) with seeds of their
own (``default_rng([EVAL_SEED + scenario index, episode])``: disjoint from the training stream
and from the scenarios' seeds). That set is ``--split dev``: choices were made looking at
it. ``--split test`` draws the same counts from
the test stream (:mod:`demo.config.seeds`), which reported figures use. ``--first-episode K`` and
``--scale M`` draw another evaluation set of the same composition from the same stream:
episodes ``K .. K + M n - 1`` of each scenario whose set has ``n`` (the default set is
``K = 0``, ``M = 1``), so a table can be checked on episodes no one has looked at.

Every method is scored after the 8-tick majority filter (reset at each skill, as in the
monitor): GMR alone, VLM alone, the MoE as the scenario's fusion rule logged it, and every
alternative fusion rule (:data:`ALTERNATIVE_RULES`: paper eq. 8, the confidence-weighted vote,
the GMR-alarm-first rule), each recomputed offline from the logged expert outputs, which do not
depend on the fusion rule in open loop.

Scores: frame-wise accuracy, precision, recall, F1, two readings of F1@50 and the detection
delay (first filtered alarm minus the first ground-truth anomaly tick, negative when early;
misses counted beside it), over all monitor ticks of the evaluation set, as percentages.

The two F1@50 readings (:mod:`detectors.metrics`):

* ``f1_50``: MS-TCN's segmental F1, every predicted run a segment (a broken alarm scores one
  TP and FPs for its other runs);
* ``f1_50_iou``: the paper's ("an anomaly detected if the frame-wise IoU of anomaly ground
  truth and detection is larger than 50 %"), one case per skill execution, since the paper
  counts and filters skill executions: a failed execution is a TP when the IoU of its
  anomalous ticks and its alarmed ticks exceeds 0.5; a successful execution with any alarm
  is an FP. The paper's F1@50 is printed beside this reading.

``runs`` is the mean number of separate alarm runs per flagged anomalous execution (1: one
unbroken alarm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo.analysis.table_one import ALTERNATIVE_RULES, METHODS
from demo.config.scenario import Overrides, load_scenario_and_task, task_scenarios
from demo.config.seeds import Split
from demo.config.task import load_task
from demo.parallel import parallel_map
from demo.run.episode import filtered_predictions, run_episode
from demo.run.rollout import load_inputs
from detectors import ExpertOutput, get_fusion, majority_filter_per_skill, metrics

EVAL_SEED = 7_000_000

# The paper's Table I (Willibald, Sliwowski, Lee), for printing beside ours.
PAPER_TABLE = {
    "box_grasping": {
        "moe": {"acc": 88.1, "pre": 96.6, "rec": 82.6, "f1": 88.3, "f1_50": 86.4, "delay_s": 0.47},
        "gmr": {"acc": 88.8, "pre": 100.0, "rec": 81.7, "f1": 87.4, "f1_50": 78.9, "delay_s": 1.20},
        "vlm": {"acc": 79.8, "pre": 95.9, "rec": 73.2, "f1": 81.6, "f1_50": 75.0, "delay_s": 1.23},
    },
    "pouring": {
        "moe": {"acc": 88.7, "pre": 88.7, "rec": 88.1, "f1": 87.2, "f1_50": 84.7, "delay_s": -0.3},
        "gmr": {"acc": 84.5, "pre": 86.9, "rec": 81.0, "f1": 83.3, "f1_50": 76.7, "delay_s": -0.4},
        "vlm": {"acc": 75.8, "pre": 88.0, "rec": 67.2, "f1": 70.2, "f1_50": 69.3, "delay_s": 0.4},
    },
}

# Episodes per scenario of the evaluation set (the paper: pouring 27 failed executions over
# four anomaly types; box grasping 47 successful and 35 unsuccessful skill executions).
EVAL_EPISODES = {
    "pouring": {
        "nominal": 10,
        "overshoot": 7,
        "dripping": 7,
        "perturbation": 7,
        "perturbation_impulsive": 0,
        "empty_bottle": 6,
        "glass_moved": 0,
        "glass_moved_mid_pour": 0,
    },
    "box_grasping": {
        "nominal": 9,
        "box_missed": 6,
        "slides_locked": 6,
        "push_free_space": 6,
        "pull_tensioning": 6,
    },
}


@dataclass(frozen=True)
class EvalJob:
    scenario_path: str
    scenario_index: int
    episode: int
    split: Split = "dev"
    overrides: Overrides = ()  # scenario fields by dotted path (``eval --set``)


def _run(job: EvalJob) -> dict:
    inputs = load_inputs(
        job.scenario_path,
        seed=EVAL_SEED + job.scenario_index,
        split=job.split,
        overrides=job.overrides,
    )
    scenario = inputs.scenario
    _, arrays, _ = run_episode(inputs, job.episode, policy="none")
    keep = {
        k: v for k, v in arrays.items() if not k.startswith("feature/") and k != "tcp_pose_base"
    }
    return {
        "anomaly": scenario.anomaly_type,
        "window": scenario.monitor.window,
        "dt": scenario.rates.monitor_period,
        "arrays": keep,
        "tie_order": [n for n in scenario.monitor.tie_order],
        "fusion": scenario.monitor.fusion,
    }


def method_predictions(run: dict) -> dict[str, np.ndarray]:
    """Filtered predictions of gmr, vlm, moe (as logged) and each alternative fusion rule
    (recomputed from the logged expert outputs)."""
    a, window = run["arrays"], run["window"]
    skill = a["skill"]
    preds = filtered_predictions(a, window)
    outputs = [
        {
            name: ExpertOutput(
                bool(np.nan_to_num(a[f"{name}/anomaly"][i]) > 0.5),
                float(np.nan_to_num(a[f"{name}/confidence"][i])),
            )
            for name in ("vlm", "gmr")
        }
        for i in range(len(skill))
    ]
    for row, rule in ALTERNATIVE_RULES.items():
        fuse = get_fusion(rule)
        raw = np.array([fuse(outs, run["tie_order"])[0] for outs in outputs], bool)
        preds[row] = majority_filter_per_skill(raw, skill, window)
    return preds


def score(runs: list[dict]) -> list[dict]:
    """One row per method: percentages, mean delay (s) and misses."""
    rows = []
    truths = [r["arrays"]["ground_truth"] > 0.5 for r in runs]
    preds = [method_predictions(r) for r in runs]
    dt = runs[0]["dt"]
    cases = [r["arrays"]["skill"] for r in runs]  # one case per skill execution
    for method in METHODS:
        p = [pr[method] for pr in preds]
        fs = metrics.frame_scores(truths, p)
        per_case = metrics.case_f1(truths, p, cases, 0.5)
        runs_ = metrics.runs_per_anomaly(truths, p, cases)
        delay = metrics.detection_delay(truths, p, dt)
        early = metrics.early_warnings(truths, p)
        mean = delay["mean_s"]
        rows.append(
            {
                "method": method,
                "acc": 100 * fs["acc"],
                "pre": 100 * fs["pre"],
                "rec": 100 * fs["rec"],
                "f1": 100 * fs["f1"],
                "f1_50": 100 * metrics.segmental_f1(truths, p, 0.5),
                "f1_50_iou": 100 * per_case["f1"],
                "cases": {k: per_case[k] for k in ("tp", "fp", "fn", "tn")},
                "runs": None if np.isnan(runs_["mean"]) else runs_["mean"],
                "runs_max": runs_["max"],
                "delay_s": None if mean is None or np.isnan(mean) else float(mean),
                "missed": int(delay["missed"]),
                # false-positive ticks before their episode's anomaly onset (early warnings)
                "fp_ticks": early["fp"],
                "fp_early_ticks": early["early"],
                "fp_early": None if np.isnan(early["share"]) else 100 * early["share"],
                "f1_early_ok": 100 * early["f1_early_ok"],
            }
        )
    return rows


def episode_plan(
    task_name: str, episodes: dict[str, int] | None = None, scale: int = 1
) -> dict[str, int]:
    """Episodes per scenario stem: ``scale`` times ``episodes`` (default
    :data:`EVAL_EPISODES`); a scenario it does not name gets 5 (:func:`evaluation_jobs`)."""
    plan = episodes or EVAL_EPISODES.get(task_name, {})
    return {stem: n * scale for stem, n in plan.items()}


def evaluation_jobs(
    task_name: str,
    split: Split = "dev",
    first_episode: int = 0,
    scale: int = 1,
    episodes: dict[str, int] | None = None,
    overrides: Overrides = (),
) -> list[EvalJob]:
    """The evaluation set's episodes: per scenario of the task, ``scale`` times its count in
    ``episodes`` (default :data:`EVAL_EPISODES`; 5 for a scenario it does not name) from
    episode ``first_episode`` on, each scenario with ``overrides`` applied.

    Raises:
        ValueError: ``first_episode < 0`` or ``scale < 1``.
        ConfigError: A scenario with the overrides does not fit the schema (checked here,
            before anything runs).
    """
    if first_episode < 0 or scale < 1:
        raise ValueError(f"need first_episode >= 0 and scale >= 1, got {first_episode}, {scale}")
    plan = episode_plan(task_name, episodes, scale)
    jobs = []
    for index, path in enumerate(task_scenarios(task_name)):
        if overrides:
            load_scenario_and_task(path, overrides)  # a bad key or value fails before any run
        n = plan.get(path.stem, 5 * scale)
        jobs += [
            EvalJob(str(path), index, e, split, tuple(overrides))
            for e in range(first_episode, first_episode + n)
        ]
    return jobs


def evaluate(
    task_name: str,
    workers: int = 2,
    progress: bool = True,
    episodes: dict[str, int] | None = None,
    split: Split = "dev",
    first_episode: int = 0,
    scale: int = 1,
    overrides: Overrides = (),
) -> dict:
    """Build the evaluation set of a split, run it open loop, score every method overall and
    per anomaly. ``first_episode`` and ``scale``: each scenario's ``n`` episodes become
    episodes ``first_episode .. first_episode + scale * n - 1``. ``overrides`` set scenario
    fields of every scenario by dotted path (``(("rates.monitor_hz", 40),)``): Table I of
    another setting on the same episodes."""
    task = load_task(task_name)
    jobs = evaluation_jobs(task_name, split, first_episode, scale, episodes, overrides)
    plan = episode_plan(task_name, episodes, scale)
    runs = list(parallel_map(_run, jobs, workers, f"eval {task_name}", progress))
    per_anomaly = {}
    for anomaly in sorted({r["anomaly"] for r in runs}):
        subset = [r for r in runs if r["anomaly"] == anomaly]
        per_anomaly[anomaly] = {"episodes": len(subset), "rows": score(subset)}
    skills_total = sum(len(np.unique(r["arrays"]["skill"])) for r in runs)
    skills_failed = sum(
        len(np.unique(r["arrays"]["skill"][r["arrays"]["ground_truth"] > 0.5])) for r in runs
    )
    return {
        "task": task.name,
        "split": split,
        "first_episode": first_episode,
        "overrides": dict(overrides),
        "episodes": len(runs),
        "episodes_per_scenario": {k: v for k, v in plan.items() if v},
        "skill_executions": {
            "successful": skills_total - skills_failed,
            "unsuccessful": skills_failed,
        },
        "fusion": ", ".join(sorted({r["fusion"] for r in runs})),
        "rows": score(runs),
        "per_anomaly": per_anomaly,
        "paper": PAPER_TABLE.get(task.name, {}),
    }
