name: dense_traffic
description: >
  Five busy lanes: at least 60 vehicles within 150 m of the ego, ego moving at 15 m/s.
env_id: highway-v0
road: {lanes_count: 5, vehicles_count: 130}
traffic:
  speed_range: [12.0, 19.0]
  window_behind: 170.0
  window_ahead: 170.0
  ego_lane_clear_ahead: 30.0
ego:
  lane_id: 2
  initial_speed: 15.0
  profile:
    - {speed: 15.0, duration: 20.0}
camera: {fps: 15, width: 640, height: 384}
sensor: {noise_sigma: 2.0}
duration: 20.0
seed: 4
