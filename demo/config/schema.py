"""The scenario and task file reference, generated from the configuration dataclasses.

``moe-demo schema`` prints it as Markdown; ``docs/scenarios.md`` holds it, and a test keeps
the two in step, so that every field a loader accepts is documented.
"""

from __future__ import annotations

import dataclasses
import inspect
import types
import typing
from collections.abc import Iterator

from demo.config.loader import _type_name
from demo.config.scenario import MonitorSettings, Scenario
from demo.config.task import TaskDefinition
from robots.registry import WORLD_CONFIGS, WORLD_TYPES


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        if dataclasses.is_dataclass(value):
            return "(section)"
    else:
        return "required"
    if isinstance(value, tuple):
        return "[" + ", ".join(str(v) for v in value) + "]"
    if isinstance(value, types.MappingProxyType | dict):
        return "{}" if not value else str(dict(value))
    return (
        "null" if value is None else str(value).lower() if isinstance(value, bool) else str(value)
    )


def _number(value: float) -> str:
    """A bound as written: integers in full (2147483647, not 2.14748e+09)."""
    return str(value) if isinstance(value, int) else f"{value:g}"


def _bounds(f: dataclasses.Field) -> str:
    m = f.metadata
    parts = []
    if "min" in m:
        parts.append(("> " if m.get("exclusive_min") else ">= ") + _number(m["min"]))
    if "max" in m:
        parts.append(f"<= {_number(m['max'])}")
    if "length" in m:
        parts.append(f"{m['length']} values")
    return ", ".join(parts)


def _inner_dataclasses(tp: object) -> list[type]:
    found = []
    for arg in typing.get_args(tp) or ():
        if isinstance(arg, type) and dataclasses.is_dataclass(arg):
            found.append(arg)
        else:
            found += _inner_dataclasses(arg)
    return found


def _retry_paragraph(cls: type) -> str:
    """An anomaly's "On a retry: ..." paragraph (what the recover policy meets), or ""."""
    paragraphs = inspect.cleandoc(cls.__doc__ or "").split("\n\n")
    found = [p for p in paragraphs if p.startswith("On a retry")]
    return " ".join(found[0].split()) if found else ""


def _section(title: str, cls: type, seen: set) -> Iterator[str]:
    if cls in seen:
        return
    seen.add(cls)
    hints = typing.get_type_hints(cls, include_extras=True)
    doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
    retry = _retry_paragraph(cls)
    yield f"### `{title}`\n\n{doc}\n" + (f"\n{retry}\n" if retry else "")
    yield "| key | type | default | allowed | meaning |\n|---|---|---|---|---|"
    nested = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if (
            f.metadata.get("registered")
            or typing.get_origin(tp) is typing.Annotated
            or any(typing.get_origin(a) is typing.Annotated for a in typing.get_args(tp))
        ):
            type_name = "mapping with `type:`"
        else:
            type_name = _type_name(tp)
        yield (
            f"| `{f.name}` | {type_name} | {_default(f)} | {_bounds(f)} | "
            f"{f.metadata.get('doc', '')} |"
        )
        if dataclasses.is_dataclass(tp):
            nested.append((f"{title}.{f.name}", tp))
        for inner in _inner_dataclasses(tp):
            nested.append((f"{title}.{f.name}", inner))
    yield ""
    for sub_title, sub in nested:
        yield from _section(sub_title, sub, seen)


def schema_markdown() -> str:
    """Every section of scenario and task files, with types, defaults, bounds and meaning."""
    seen: set = set()
    lines = ["## Scenario files\n"]
    lines += list(_section("scenario", Scenario, seen))
    lines += list(_section("monitor", MonitorSettings, seen))
    lines.append(
        "### `anomaly` types\n\nPick one of the task world's with `type:`; a value written "
        "`[low, high]` is drawn uniformly per episode.\n"
    )
    for world, entry in sorted(WORLD_TYPES.items()):
        for name, cls in sorted(entry.anomalies.items()):
            lines += list(_section(f"anomaly (type: {name}, world {world})", cls, seen))
    lines.append("## Task files (`scenarios/tasks/*.yaml`)\n")
    lines += list(_section("task", TaskDefinition, seen))
    for name, cls in sorted(WORLD_CONFIGS.items()):
        lines += list(_section(f"world (type: {name})", cls, seen))
    return "\n".join(lines) + "\n"


def all_field_names() -> set[str]:
    """Every key a scenario or task file may hold (for the documentation test)."""
    names: set[str] = set()

    def walk(cls: type, seen: set) -> None:
        if cls in seen:
            return
        seen.add(cls)
        hints = typing.get_type_hints(cls, include_extras=True)
        for f in dataclasses.fields(cls):
            names.add(f.name)
            tp = hints[f.name]
            if dataclasses.is_dataclass(tp):
                walk(tp, seen)
            for inner in _inner_dataclasses(tp):
                walk(inner, seen)

    seen: set = set()
    anomalies = [cls for entry in WORLD_TYPES.values() for cls in entry.anomalies.values()]
    for cls in (Scenario, TaskDefinition, *anomalies, *WORLD_CONFIGS.values()):
        walk(cls, seen)
    return names
