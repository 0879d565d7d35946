name: euro_ncap_aeb
protocol: Euro NCAP AEB Car-to-Car v4.3 (rear tests CCRs, CCRm, CCRb)
description: >
  The AEB function alone, on an empty three-lane track: the driver holds the test speed and only the
  AEB (warning, then braking) reacts to the target, which it sees through flowdet's delayed detections.
  CCRs cells up to 50 km/h are AEB cells, 55-80 km/h FCW cells.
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
  - name: CCRs
    kind: stationary
    scoring: ncap_band
    ego_kmh: [10, 15, 20, 25, 30, 35, 40, 45, 50, 55, 60, 65, 70, 75, 80]
    target_kmh: 0
    overlaps_pct: [50, 75, 100]
    fcw_from_kmh: 55
  - name: CCRm
    kind: moving
    scoring: ncap_band
    ego_kmh: [30, 35, 40, 45, 50, 55, 60, 65, 70, 75, 80]
    target_kmh: 20
    overlaps_pct: [50, 75, 100]
    fcw_from_kmh: 55
  - name: CCRb
    kind: braking
    scoring: ncap_band
    ego_kmh: [50]
    headway_m: [12, 40]
    deceleration: [2, 6]
    overlaps_pct: [100]
