name: stop_and_go
description: >
  Ego in the left lane repeatedly brakes to a full stop and drives off to 22 m/s while
  traffic keeps flowing in the other lanes.
env_id: highway-v0
road: {lanes_count: 4, vehicles_count: 40, vehicles_density: 1.2}
traffic:
  speed_range: [18.0, 26.0]
  class_mix: {car: 0.8, truck: 0.15, bus: 0.05}
  ego_lane_clear_ahead: 120.0
ego:
  lane_id: 0
  initial_speed: 22.0
  max_deceleration: 5.0
  profile:
    - {speed: 22.0, duration: 5.0}
    - {speed: 0.0, duration: 12.0}
    - {speed: 22.0, duration: 9.0}
    - {speed: 0.0, duration: 12.0}
camera: {fps: 15, width: 640, height: 384, hfov_deg: 70.0, mount: [1.0, 0.0, 1.4], pitch_deg: 2.0}
sensor:
  noise_sigma: 2.0
  motion_blur_shutter: 0.3
  exposure: {base: 1.0, amplitude: 0.08, period: 12.0}
duration: 38.0
seed: 1
