"""From the parameter table to the configuration of every core, in one place.

The controller gains' defaults are derived from the vessel model (pole placement (4.10) on the
linear models (4.8)/(4.9), Tables 4.2-4.4), so a change of payload retunes them; the parameter
table then holds what the user set. :func:`model_derived_defaults` computes the derived values
for the table's declaration, :func:`build_configuration` turns a table back into the frozen
configurations of the navigation filter, the guidance and the controllers.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from autopilot.control.allocation import AllocationParameters
from autopilot.control.course_controller import COURSE_CONTROLLER_VALUES
from autopilot.control.pi_surge import SurgeGains
from autopilot.control.pid_course import PidCourseGains
from autopilot.control.pid_smc import PidSmcGains
from autopilot.control.super_twisting import StcGains
from autopilot.docking.maneuver import DockingParameters
from autopilot.guidance.los import LosParameters
from autopilot.guidance.reference_model import ReferenceModelParameters
from autopilot.navigation.estimator import NavigationParameters
from autopilot.vehicle.parameters import ParameterTable, default_parameter_specs
from plant.otter import OtterModel
from plant.thrusters import ThrusterParameters

#: CRS_CTRL value -> course controller name of ``make_course_controller``.
COURSE_CONTROLLER_NAMES = {value: name for name, value in COURSE_CONTROLLER_VALUES.items()}


@dataclass(frozen=True)
class VesselModel:
    """The vessel model the autopilot is designed for (hull and propellers)."""

    hull: OtterModel
    thrusters: ThrusterParameters

    @classmethod
    def otter(cls) -> VesselModel:
        """The thesis' Otter (no payload) with instantaneous shaft dynamics."""
        return cls(OtterModel.from_parameters(), ThrusterParameters())


@dataclass(frozen=True)
class AutopilotConfiguration:
    """Everything the cores need, derived from one parameter table."""

    course_controller: str
    surge: SurgeGains
    pid: PidCourseGains
    pidsmc: PidSmcGains
    stc: StcGains
    course_reference: ReferenceModelParameters
    surge_reference: ReferenceModelParameters
    los: LosParameters
    cruise_speed_mps: float
    allocation: AllocationParameters
    navigation: NavigationParameters
    docking: DockingParameters
    dock_camera_sigma_m: float
    dock_camera_sigma_per_m: float


def model_derived_defaults(vessel: VesselModel) -> dict[str, float]:
    """Parameter defaults derived from the vessel model (gains and reference models)."""
    surge = SurgeGains.from_model(vessel.hull, vessel.thrusters)
    pid = PidCourseGains.from_model(vessel.hull, vessel.thrusters)
    smc = PidSmcGains.from_model(vessel.hull, vessel.thrusters)
    stc = StcGains.from_model(vessel.hull, vessel.thrusters)
    crs = ReferenceModelParameters.course()
    spd = ReferenceModelParameters.surge()
    return {
        "SPD_KP": surge.K_p,
        "SPD_KI": surge.K_i,
        "SPD_IMAX": max(surge.tau_1_max, -surge.tau_1_min),
        "CRS_PID_KP": pid.K_p,
        "CRS_PID_KI": pid.K_i,
        "CRS_PID_KD": pid.K_d,
        "CRS_PID_IMAX": pid.integral_limit_Nm,
        "SMC_LAMBDA": smc.lambda_,
        "SMC_KD": smc.K_d,
        "SMC_EPS": smc.eps,
        "SMC_R1": smc.r_1,
        "SMC_R2": smc.r_2,
        "STC_OMEGA": stc.omega,
        "STC_GAMMA": stc.gamma,
        "STC_EPS": stc.eps,
        "STC_ALPHA_M": stc.alpha_m,
        "STC_ALPHA_MAX": stc.alpha_max,
        "STC_LAMBDA1": stc.lambda_1,
        "STC_LAMBDA2": stc.lambda_2,
        "STC_EPS_SAT": stc.eps_sat,
        "CRS_REF_WN": crs.omega_n,
        "CRS_REF_ZETA": crs.zeta,
        "CRS_REF_RMAX": crs.rate_max,
        "CRS_REF_AMAX": crs.accel_max,
        "SPD_REF_WN": spd.omega_n,
        "SPD_REF_ZETA": spd.zeta,
        "SPD_REF_RMAX": spd.rate_max,
        "SPD_REF_AMAX": spd.accel_max,
    }


def default_parameter_table(vessel: VesselModel) -> ParameterTable:
    """The parameter table with model-derived defaults."""
    return ParameterTable(default_parameter_specs(model_derived_defaults(vessel)))


def build_configuration(table: ParameterTable, vessel: VesselModel) -> AutopilotConfiguration:
    """Turn parameter values into the cores' frozen configurations.

    Raises
    ------
    ValueError
        (from the dataclasses' validation) if a combination of values is inconsistent.
    """
    p = table.get
    surge = dataclasses.replace(
        SurgeGains.from_model(vessel.hull, vessel.thrusters),
        K_p=p("SPD_KP"),
        K_i=p("SPD_KI"),
        integral_limit_N=max(p("SPD_IMAX"), 1e-6),
    )
    pid = dataclasses.replace(
        PidCourseGains.from_model(vessel.hull, vessel.thrusters),
        K_p=p("CRS_PID_KP"),
        K_i=p("CRS_PID_KI"),
        K_d=p("CRS_PID_KD"),
        integral_limit_Nm=max(p("CRS_PID_IMAX"), 1e-6),
    )
    pidsmc = dataclasses.replace(
        PidSmcGains.from_model(vessel.hull, vessel.thrusters),
        lambda_=p("SMC_LAMBDA"),
        K_d=p("SMC_KD"),
        eps=p("SMC_EPS"),
        r_1=p("SMC_R1"),
        r_2=p("SMC_R2"),
        boundary_layer="sigmoid" if p("SMC_BLAYER") == 0 else "saturation",
    )
    stc = dataclasses.replace(
        StcGains.from_model(vessel.hull, vessel.thrusters),
        omega=p("STC_OMEGA"),
        gamma=p("STC_GAMMA"),
        eps=p("STC_EPS"),
        alpha_m=p("STC_ALPHA_M"),
        alpha_max=p("STC_ALPHA_MAX"),
        lambda_1=p("STC_LAMBDA1"),
        lambda_2=p("STC_LAMBDA2"),
        eps_sat=p("STC_EPS_SAT"),
    )
    course_reference = dataclasses.replace(
        ReferenceModelParameters.course(),
        omega_n=p("CRS_REF_WN"),
        zeta=p("CRS_REF_ZETA"),
        rate_max=p("CRS_REF_RMAX"),
        accel_max=p("CRS_REF_AMAX"),
    )
    surge_reference = dataclasses.replace(
        ReferenceModelParameters.surge(),
        omega_n=p("SPD_REF_WN"),
        zeta=p("SPD_REF_ZETA"),
        rate_max=p("SPD_REF_RMAX"),
        accel_max=p("SPD_REF_AMAX"),
    )
    los = dataclasses.replace(
        LosParameters(),
        lookahead_m=p("LOS_LOOKAHEAD"),
        acceptance_radius_m=p("WP_RADIUS"),
        integral=p("LOS_MODE") == 1,
        sigma=p("LOS_ILOS_SIGMA"),
    )
    navigation = dataclasses.replace(
        NavigationParameters(),
        accel_noise_mps2=p("NAV_ACC_NSE"),
        accel_bias_rw_mps2_sqrts=p("NAV_ACCB_NSE"),
        gyro_noise_radps=p("NAV_GYR_NSE"),
        gyro_bias_rw_radps_sqrts=p("NAV_GYRB_NSE"),
        gnss_pos_sigma_m=p("NAV_GPS_P_NSE"),
        gnss_vel_sigma_mps=p("NAV_GPS_V_NSE"),
        gnss_heading_sigma_rad=p("NAV_HDG_NSE"),
        pos_sigma_max_m=p("NAV_POS_SIGMAX"),
    )
    return AutopilotConfiguration(
        course_controller=COURSE_CONTROLLER_NAMES[int(p("CRS_CTRL"))],
        surge=surge,
        pid=pid,
        pidsmc=pidsmc,
        stc=stc,
        course_reference=course_reference,
        surge_reference=surge_reference,
        los=los,
        cruise_speed_mps=p("WP_SPEED"),
        allocation=AllocationParameters.from_model(vessel.hull, vessel.thrusters),
        navigation=navigation,
        docking=DockingParameters(
            radius_m=p("DOCK_RADIUS"),
            speed_mps=p("DOCK_SPEED"),
            retries=int(p("DOCK_RETRIES")),
            line_m=p("DOCK_LINE_LEN"),
            final_m=p("DOCK_FINAL_DIST"),
            xte_max_m=p("DOCK_XTE_MAX"),
            heading_max_rad=p("DOCK_HDG_MAX"),
            lost_s=p("DOCK_LOST_S"),
            pos_tol_m=p("DOCK_POS_TOL"),
            heading_tol_rad=p("DOCK_HDG_TOL"),
            settle_s=p("DOCK_SETTLE_S"),
            hold_timeout_s=p("DOCK_HOLD_TIME"),
            touch_speed_mps=min(0.1, p("DOCK_SPEED")),
            approach_lookahead_m=p("LOS_LOOKAHEAD"),
        ),
        dock_camera_sigma_m=p("DOCK_CAM_NSE"),
        dock_camera_sigma_per_m=p("DOCK_CAM_NSE_PM"),
    )
