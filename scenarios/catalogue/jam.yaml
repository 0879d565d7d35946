name: jam
description: >
  Traffic and ego brake together to a standstill, wait, then move off again.
env_id: highway-v0
road: {lanes_count: 3, vehicles_count: 40, vehicles_density: 1.5}
traffic:
  speed_range: [13.0, 16.0]
  speed_profile:
    - {scale: 1.0, duration: 5.0}
    - {scale: 0.0, duration: 9.0}
    - {scale: 0.9, duration: 10.0}
ego:
  lane_id: 1
  initial_speed: 14.0
  profile:
    - {speed: 14.0, duration: 5.0}
    - {speed: 0.0, duration: 9.0}
    - {speed: 12.0, duration: 10.0}
camera: {fps: 15, width: 640, height: 384}
sensor:
  noise_sigma: 2.0
  exposure: {base: 0.9, amplitude: 0.1, period: 8.0}
  lighting: {sun_elevation_deg: 25.0, ambient: 0.5}
duration: 24.0
seed: 3
