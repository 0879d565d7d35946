name: un_r152
protocol: UN Regulation No. 152 (AEBS, M1 vehicles), car targets
description: >
  The AEB function alone against a stationary car and a car at 20 km/h, as UN R152's test points for
  M1 vehicles; a case passes when the impact speed stays within the regulation's maximum for its
  relative speed (no impact up to 40 km/h).
function:
  acc: null
  aeb: {fcw_ttc_s: 2.6, brake_deceleration: 3.5, full_deceleration: 6.0, max_deceleration: 9.5}
camera: {fps: 15, width: 640, height: 384, hfov_deg: 70.0, mount: [1.0, 0.0, 1.4], pitch_deg: 2.0}
sensor:
  noise_sigma: 2.0
  motion_blur_shutter: 0.3
  exposure: {base: 1.0, amplitude: 0.08, period: 12.0}
lanes_count: 3
ego_lane: 1
seed: 1
families:
  - name: Stationary
    kind: stationary
    scoring: r152
    ego_kmh: [20, 40, 42, 60]
  - name: Moving
    kind: moving
    scoring: r152
    ego_kmh: [30, 60]
    target_kmh: 20
