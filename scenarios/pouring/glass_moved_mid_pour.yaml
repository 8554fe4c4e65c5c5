# A person slides the glass aside while juice flows. The stream leaves the glass a few tenths
# of a second into the slide, before a confirmed detection plus a stop can end the flow: this
# case is detected, and its spill reduced, but stopping cannot prevent it.
extends: glass_moved.yaml
name: pouring_glass_moved_mid_pour
seed: 650
anomaly:
  type: glass_moved
  progress: [0.3, 0.45]
expect:
  # no prevention goal: the stream leaves the moving glass before any stop can take effect
  prevention_rate: null
