"""How close the monitor comes to a perfect detector: the oracle's prevention against its
latency, and each harm-bound episode's point of no return."""
