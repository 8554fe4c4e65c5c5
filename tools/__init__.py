"""Developer tools: investigations a model developer runs by hand (``python -m tools.NAME``).
Not part of the installed package; each module's docstring says when to run it."""
