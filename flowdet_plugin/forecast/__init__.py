"""Forecasting results from their capture time to the time they are used (by flow inside each box, or a tracker)."""
