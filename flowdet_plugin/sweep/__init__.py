"""Sweeps: scenarios x seeds x policies x ... run locally (process pool) or on Ray, resumable."""
