"""The autopilot: navigation, guidance, control, vehicle logic and the MAVLink node."""
