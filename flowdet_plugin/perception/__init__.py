"""Runs the chosen action on a frame (ODN or Hybrid) above the numbers-only selection layer."""
