name: cruise
description: >
  Ego cruising with the traffic at ~24 m/s: vehicles stay nearly still in the image while the
  road streams by.
env_id: highway-v0
road: {lanes_count: 4, vehicles_count: 40, vehicles_density: 1.0}
traffic:
  speed_range: [22.5, 25.5]
  ego_lane_clear_ahead: 40.0
ego:
  lane_id: 1
  initial_speed: 24.0
  profile:
    - {speed: 24.0, duration: 30.0}
camera: {fps: 15, width: 640, height: 384}
sensor: {noise_sigma: 2.0, motion_blur_shutter: 0.3}
duration: 30.0
seed: 2
