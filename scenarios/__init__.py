"""Scenarios: seeded highway-env traffic from typed YAML specs, with the ego's speed scripted between
stopped and moving.

- ``spec``: ``ScenarioSpec``; ``yaml_model``: YAML -> a validated model with named errors;
  ``catalogue``: the shipped YAML files; ``seeds``: the training / evaluation seed split;
- ``simulation``: one tick per camera frame; ``traffic``: IDM/MOBIL drivers that can stop;
  ``vehicle_models``: the vehicle mix; ``fast_road``: two exact shortcuts of highway-env's road;
- ``highway_state``: vehicles -> the renderer's world state; ``road_geometry``: the road surface and
  markings; ``compute``: the platform's compute over time.
"""
