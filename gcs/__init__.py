"""The ground station: mission files, MAVLink client, SITL runner, Monte-Carlo."""
