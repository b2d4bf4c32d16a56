"""The Otter USV simulator: 6-DOF physics, thrusters, currents, sensors and the HIL link."""
