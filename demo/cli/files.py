"""``moe-demo check`` and ``moe-demo schema``: validate scenario and task files, print their
reference."""

from __future__ import annotations

import argparse

from demo.config.loader import load_yaml
from demo.config.scenario import load_scenario_and_task
from demo.config.schema import schema_markdown
from demo.config.task import load_task


def _check(args: argparse.Namespace) -> int:
    for path in args.scenarios:
        if "skills" in load_yaml(path):  # a task file (scenarios/tasks/*.yaml)
            task = load_task(path)
            print(f"{path}: ok (task {task.name}, skills {', '.join(s.id for s in task.skills)})")
            continue
        scenario, _ = load_scenario_and_task(path)  # the task, if named, is validated too
        print(f"{path}: ok ({scenario.name}, {scenario.episodes} episodes, seed {scenario.seed})")
    return 0


def _schema(args: argparse.Namespace) -> int:
    print(schema_markdown(), end="")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    check = sub.add_parser("check", help="validate scenario and task files")
    check.add_argument("scenarios", nargs="+", help="scenario or task YAML files")
    check.set_defaults(func=_check)

    schema = sub.add_parser("schema", help="print the scenario/task file reference (Markdown)")
    schema.set_defaults(func=_schema)
