"""The run path: one episode assembled from (scenario, task, models), run closed loop beside its
open-loop twin, and recorded as typed records and ``.npz`` logs. Imports only
:mod:`demo.config` of the demo packages."""
