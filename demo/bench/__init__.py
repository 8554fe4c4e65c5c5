"""``moe-demo bench`` and ``moe-demo controller``: speed figures measured side by side, the
loop's profile, and the impedance controller's checks."""
