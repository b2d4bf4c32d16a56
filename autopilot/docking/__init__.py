"""Docking: the approach to the berth, the line-up, the stop on it and the retries."""
