"""Scenario and task files: the strict YAML loader, their frozen dataclasses, the seed streams
and the generated file reference. Everything a run is configured with is validated here."""
