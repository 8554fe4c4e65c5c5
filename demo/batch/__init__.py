"""Many episodes at once: suites and sweeps over worker processes (or Ray), resumable result
files, and the paper's Table I evaluation set."""
