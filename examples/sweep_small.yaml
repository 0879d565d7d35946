# A small sweep: 3 policies x 3 held-out seeds of stop_and_go, 150 frames each at 320x192
# (about 3 minutes on 2 cores). Run it, stop it with Ctrl-C, run it again: it resumes.
#
#   flowdet sweep examples/sweep_small.yaml --out runs/sweep_small              # local, 2 workers
#   flowdet sweep examples/sweep_small.yaml --out runs/sweep_small_ray --backend ray
name: small
kind: run
scenarios: [stop_and_go]
seeds: "20:23"
actions: paper        # the paper's pair (odn, hybrid), behind its queue
schedulers: [fifo]
policies: [odn, hybrid, lyapunov]
V: [0.1]
platform_scale: [24]
frames: 150
size: 320x192
