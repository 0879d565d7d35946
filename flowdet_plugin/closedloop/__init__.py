"""Perception in the loop: range from boxes, a lead tracker, delayed results, an ACC, criteria."""
