name: roundabout
description: >
  highway-env's roundabout-v1: curved lanes, the ego slows, pauses at the entry and drives round.
env_id: roundabout-v1
traffic:
  speed_range: [6.0, 9.0]
  recycle: false
ego:
  initial_speed: 8.0
  loop: false
  profile:
    - {speed: 8.0, duration: 2.0}
    - {speed: 0.0, duration: 4.0}
    - {speed: 7.0, duration: 10.0}
camera: {fps: 15, width: 640, height: 384, far: 150.0}
sensor: {noise_sigma: 2.0}
duration: 15.0
seed: 5
road: {vehicles_count: 8}
