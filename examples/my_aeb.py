"""A user's own AEB, written against flowdet's driving-function contract (docs/functions.md).

It reads the reference tracker's tracks, warns when the time to collision with the nearest object in its path
falls below ``warn_ttc_s`` and brakes at ``deceleration`` once it falls below ``brake_ttc_s``, then holds the
brake to a standstill. Run it through the Euro NCAP AEB grid beside the suite's own function:

    flowdet test-scenarios euro_ncap_aeb --function suite examples/my_aeb.py:MyAeb \\
        --cases 'CCRs_*_o100' --perception ground_truth --out runs/my_aeb

Its parameters come from a YAML mapping (``--function my_aeb.yaml`` holding
``{class: "examples/my_aeb.py:MyAeb", params: {brake_ttc_s: 1.4}}``) and reach ``reset`` as ``spec.params``.
"""

from __future__ import annotations

from flowdet_plugin.closedloop.contract import Command


class MyAeb:
    """A TTC-only AEB: constant closing speed, one braking stage."""

    level = "tracks"  # or "detections": the boxes themselves, each with its monocular range

    def reset(self, spec) -> None:
        p = spec.params
        self.warn_ttc = float(p.get("warn_ttc_s", 2.4))  # [s]
        self.brake_ttc = float(p.get("brake_ttc_s", 1.8))  # [s]
        self.deceleration = float(p.get("deceleration", 9.0))  # [m/s^2]
        self.half_path = spec.ego_width / 2 + 0.7  # [m] an object this close to the centre line is in the path
        self.warned = self.braking = False

    def step(self, t, ego, objects):
        ahead = [o for o in objects if o.position.x > 0.0 and abs(o.position.y) < self.half_path]
        if ahead:
            lead = min(ahead, key=lambda o: o.position.x)
            closing = -lead.velocity.x  # [m/s] relative to the ego
            if closing > 0.1:
                ttc = lead.position.x / closing
                self.warned = self.warned or ttc < self.warn_ttc
                self.braking = self.braking or ttc < self.brake_ttc
        if self.braking:
            return Command(-self.deceleration, fcw=self.warned, braking=True)
        return Command(None, fcw=self.warned)  # None: the driver keeps the set speed
