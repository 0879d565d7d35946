name: lead_brake
description: >
  The ego cruises at 25 m/s 40 m behind a lead car that brakes hard (7 m/s^2) to a full stop,
  waits, and drives off again, while traffic flows in the other lanes. Run closed-loop
  (`flowdet test-scenarios lead_brake`), the ego's speed comes from an ACC that sees the lead
  only through flowdet's detections, delayed by the compute queue.
env_id: highway-v0
road: {lanes_count: 3, vehicles_count: 24, vehicles_density: 1.0}
traffic:
  speed_range: [20.0, 26.0]
  class_mix: {car: 0.8, truck: 0.15, bus: 0.05}
  ego_lane_clear_ahead: 250.0
ego:
  lane_id: 1
  initial_speed: 25.0
  max_deceleration: 8.0
  profile:
    - {speed: 25.0, duration: 30.0}
lead:
  gap: 40.0
  initial_speed: 25.0
  max_deceleration: 7.0
  max_acceleration: 2.0
  profile:
    - {speed: 25.0, duration: 6.0}
    - {speed: 0.0, duration: 6.0}
    - {speed: 20.0, duration: 20.0}
camera: {fps: 15, width: 640, height: 384, hfov_deg: 70.0, mount: [1.0, 0.0, 1.4], pitch_deg: 2.0}
sensor:
  noise_sigma: 2.0
  motion_blur_shutter: 0.3
  exposure: {base: 1.0, amplitude: 0.08, period: 12.0}
criteria:
  no_collision: true
  min_ttc_s: 1.5
  min_gap_m: 2.0
  max_queue_mean: 5.0
  max_queue_max: 20.0
  min_recall: {overall: 0.3}
duration: 22.0
seed: 1
