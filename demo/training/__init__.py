"""``moe-demo train``: demonstrations to DMPs and the GMR, simulated executions to the VLM's
dataset and weights, both experts calibrated, and the model directory's manifest."""
