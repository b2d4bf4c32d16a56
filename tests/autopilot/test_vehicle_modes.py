"""Mode changes and AUTO's phases of the Vehicle core, in lockstep with the plant core."""

from __future__ import annotations

from closed_loop import deliver, make_vehicle, scenario_path, sensor_frame

from autopilot.vehicle.mission_items import MissionPlan
from autopilot.vehicle.modes import Mode
from autopilot.vehicle.vehicle import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    AutoPhase,
    MissionState,
    StatusText,
    Vehicle,
)
from plant.scenario import load_scenario
from plant.sim import PlantSim


def _texts(vehicle: Vehicle) -> list[str]:
    return [e.text for e in vehicle.drain_events() if isinstance(e, StatusText)]


def _ready(vehicle: Vehicle, plant: PlantSim) -> None:
    out = plant.initial_output
    while not vehicle.nav_ready:
        deliver(vehicle, sensor_frame(out.imu, out.gnss))
        vehicle.control_step()
        out = plant.step_commands(0.0, 0.0)
        assert plant.time_s < 10.0, "navigation not ready after 10 s"


def test_the_thesis_mission_goes_through_route_berth_leg_docking_to_complete() -> None:
    plant = PlantSim(load_scenario(scenario_path(1)))
    vehicle = make_vehicle("stc")
    _ready(vehicle, plant)
    assert vehicle.auto_phase is None
    vehicle.mission_start()
    vehicle.arm()
    phases = [vehicle.auto_phase]
    out = plant.initial_output
    while vehicle.mission_state is not MissionState.COMPLETE and plant.time_s < 300.0:
        out = plant.step_commands(*vehicle.commands)
        deliver(vehicle, sensor_frame(out.imu, out.gnss))
        vehicle.control_step()
        if vehicle.auto_phase is not phases[-1]:
            phases.append(vehicle.auto_phase)
    assert phases == [
        AutoPhase.ENTERING,
        AutoPhase.ROUTE,
        AutoPhase.BERTH_LEG,
        AutoPhase.DOCKING,
        AutoPhase.COMPLETE,
    ]
    assert vehicle.mode is Mode.AUTO


def test_a_requested_mode_is_announced_once_and_refused_with_the_reason() -> None:
    vehicle = make_vehicle("pid")
    vehicle.drain_events()
    assert vehicle.set_mode(Mode.LOITER).result == MAV_RESULT_ACCEPTED
    assert _texts(vehicle) == ["Mode LOITER"]
    assert vehicle.set_mode(Mode.LOITER).result == MAV_RESULT_ACCEPTED
    assert _texts(vehicle) == []
    vehicle.set_plan(MissionPlan(0))
    refused = vehicle.set_mode(Mode.AUTO)
    assert (refused.result, refused.text) == (MAV_RESULT_FAILED, "AUTO: no mission loaded")
    assert vehicle.mode is Mode.LOITER


def test_mission_start_announces_auto_only_when_the_mode_changes() -> None:
    vehicle = make_vehicle("pid")
    vehicle.drain_events()
    vehicle.mission_start()
    assert _texts(vehicle) == ["Mode AUTO"]
    vehicle.mission_start()
    assert _texts(vehicle) == []
    assert vehicle.auto_phase is AutoPhase.ENTERING
