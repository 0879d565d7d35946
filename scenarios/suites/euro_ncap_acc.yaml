name: euro_ncap_acc
protocol: Euro NCAP 2026 Vehicle Assistance, ACC with AEB (CCRs, CCRm, CCRb, cut-in, cut-out)
description: >
  The ACC with its AEB on an empty three-lane track, the set speed the test speed, seeing the road
  only through flowdet's delayed detections. Full points when the speed reduction exceeds the relative
  speed less 2 km/h, half when it exceeds 15 km/h. The targets start 7 s of closing away (at most
  200 m), where the ACC must first see them. The ACC keeps a 1.0 s time headway (its shortest
  setting, as the protocol's CCRb asks).
function:
  acc: {time_headway_s: 1.0, standstill_gap_m: 4.0, max_acceleration: 1.5, comfortable_deceleration: 3.0, max_deceleration: 8.0}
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
    scoring: acc
    ego_kmh: [30, 50, 70, 90]
    start_ttc_s: 7.0
  - name: CCRm
    kind: moving
    scoring: acc
    ego_kmh: [50, 70, 90]
    target_kmh: 20
    start_ttc_s: 7.0
  - name: CCRb
    kind: braking
    scoring: acc
    ego_kmh: [50, 90]
    time_headway_s: 1.0
    deceleration: [4]
    steady_s: 3.0
  - name: CutIn
    kind: cut_in
    scoring: acc
    ego_kmh: [50, 120]
    other_kmh: [10, 70]
    lane_change_ttc_s: [2.5, 3.0]
  - name: CutOut
    kind: cut_out
    scoring: acc
    ego_kmh: [70, 90]
    other_kmh: [50, 70]
    lane_change_ttc_s: [3.0, 3.0]
