# The bare arm on the table: what the Foundation layer can run (`moe-demo check` validates it).
name: panda_hold
episodes: 1
seed: 0
world:
  solver_iterations: 50
rates:
  physics_hz: 1000
  control_hz: 1000
  monitor_hz: 20
controller:
  stiffness: [1500, 1500, 1500, 100, 100, 100]
  damping_ratio: 1.0
sensors:
  force_noise_std: 0.1
  lowpass_hz: 30
camera:
  width: 96
  height: 96
  rate_hz: 10
