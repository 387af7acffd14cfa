"""The one configuration schema: every parameter the paper names, with its value as default.

Sections follow the paper: Table 2 (controllers and common navigation parameters), the speed
schedule, the localization quality gates (Sec. Coordinate and Localization Conventions), the
safety chain (Sec. Safety, Arbitration, and Operational Behavior), the evaluation protocol
(Sec. Evaluation Design), plus the appliance's own settings (ports, server, simulator).

This module is pure (no file I/O): ``app.config`` loads a YAML/JSON file into :class:`Config`.
No other module holds these numbers; code reads them from a ``Config`` instance.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---------------------------------------------------------------- control (Table 2)


class CommonControl(_Section):
    """Table 2, "Common" rows, and the shared speed schedule (Sec. Path-Following Controllers)."""

    control_rate_hz: float = Field(10.0, gt=0, description="T_c = 1/rate = 0.1 s")
    v_ref_mps: float = Field(1.0, gt=0, description="nominal speed v_ref")
    omega_max_radps: float = Field(0.65, gt=0, description="|omega| <= omega_max")
    goal_radius_m: float = Field(0.30, gt=0, description="r_g")
    alignment_threshold_rad: float = Field(0.10, gt=0, description="in-place turn until |e_psi| < this")
    cross_track_abort_m: float = Field(1.0, gt=0, description="hard |e_y| > 1.0 m abort")
    min_speed_ratio: float = Field(0.2, ge=0, le=1, description="one floor on the scheduled speed as a whole")
    start_ramp_m: float = Field(2.0, ge=0, description="initial ramp length along the segment")
    start_ramp_initial_ratio: float = Field(0.5, ge=0, le=1, description="speed fraction at segment start")
    terminal_ramp_m: float = Field(3.0, ge=0, description="terminal ramp: v_d reduced over the final 3 m")
    max_state_age_s: float = Field(0.25, gt=0, description="follower rejects a state older than this")

    @property
    def period_s(self) -> float:
        return 1.0 / self.control_rate_hz


class AlignmentTurn(_Section):
    """In-place proportional turn before forward motion on a new segment."""

    gain: float = Field(1.0, gt=0, description="omega = gain * e_psi")
    min_rate_radps: float = Field(0.3, ge=0, description="floor so the turn finishes against friction")
    max_rate_radps: float = Field(0.5, gt=0, description="cap, below omega_max")


class PurePursuit(_Section):
    """Eq. (pp)."""

    lookahead_min_m: float = Field(1.5, gt=0)
    lookahead_max_m: float = Field(6.0, gt=0)
    lookahead_gain_s: float = Field(2.5, gt=0, description="k_L")
    epsilon_l_m: float = Field(1e-6, gt=0, description="epsilon_L guard on the look-ahead distance")


class PID(_Section):
    """Eqs. (pid) and (pid-map)."""

    kp: float = 0.45
    ki: float = 0.05
    kd: float = 0.20
    v_perp_max_mps: float = Field(0.4, gt=0)
    epsilon_m: float = Field(0.5, gt=0, description="virtual point ahead of the chassis")
    k_psi: float = 1.35
    # Anti-windup (documented in nav.controllers.pid): the integral only accumulates while
    # |e_y| is inside this band (conditional integration), and K_i*I is clamped to +-v_perp_max.
    # 0.25 m: the integral stays off through the approach and the corners (offsets of 0.3 m), but
    # is free to remove the steady offset an IMU yaw bias gives the virtual-point law (~2.6 cm per
    # degree). sim-eval, 6 runs, PID rows MAE single/dual: band 0.02 m 18.2/12.0 mm, 0.25 m
    # 12.1/10.0 mm, 1.0 m 12.1/10.0 mm (see the nav.controllers.pid docstring).
    integral_band_m: float = Field(0.25, gt=0, description="integrate only while |e_y| <= band")


class NMPC(_Section):
    """Eqs. (nmpc-dynamics) and (nmpc-cost); Table 2 NMPC rows."""

    horizon: int = Field(8, ge=1, description="N")
    dt_pred_s: float = Field(0.25, gt=0, description="Delta t_p, distinct from T_c")
    q_y: float = 8.0
    q_psi: float = 4.0
    q_g: float = 2.0
    q_y_f: float = 12.0
    q_psi_f: float = 8.0
    q_g_f: float = 6.0
    r_v: float = 0.8
    r_omega: float = 0.4
    r_dv: float = 0.5
    r_domega: float = 1.2
    q_s: float = 1.0
    v_min_mps: float = Field(0.0, ge=0)
    max_iter: int = Field(40, ge=1)
    tol: float = Field(1e-3, gt=0)
    deadline_ms: float = Field(50.0, gt=0, description="solve-time budget; past it the fallback applies")


class Hybrid(_Section):
    """Eq. (hybrid): segment classes."""

    nmpc_max_m: float = Field(3.0, gt=0, description="L_i <= 3 m -> NMPC")
    pid_min_m: float = Field(15.0, gt=0, description="L_i >= 15 m -> PID; between -> PP")


class Control(_Section):
    common: CommonControl = CommonControl()
    alignment: AlignmentTurn = AlignmentTurn()
    pp: PurePursuit = PurePursuit()
    pid: PID = PID()
    nmpc: NMPC = NMPC()
    hybrid: Hybrid = Hybrid()
    default_controller: Literal["pp", "pid", "nmpc", "hybrid"] = "hybrid"


# ---------------------------------------------------------------- localization


class Datum(_Section):
    """Session datum: first accepted RTK-fixed fix, or a surveyed datum."""

    mode: Literal["first_fix", "surveyed"] = "first_fix"
    lat_deg: float | None = Field(None, ge=-90, le=90)
    lon_deg: float | None = Field(None, ge=-180, le=180)
    h_m: float = 0.0

    @model_validator(mode="after")
    def _surveyed_needs_coordinates(self) -> "Datum":
        if self.mode == "surveyed" and (self.lat_deg is None or self.lon_deg is None):
            raise ValueError("datum.mode 'surveyed' needs lat_deg and lon_deg")
        return self


class SingleGnssImu(_Section):
    """Eq. (imu-yaw) and the single-branch skew rule."""

    yaw_sign: float = Field(1.0, description="m_psi")
    yaw_offset_deg: float = Field(90.0, description="psi_off")
    max_skew_s: float = Field(0.25, gt=0, description="|t_heading - t_position| <= 0.25 s")
    required_quality: int = Field(4, description="GGA quality: RTK fixed")
    max_imu_age_s: float = Field(0.25, gt=0, description="an IMU sample older than this is lost")
    max_fix_age_s: float = Field(0.25, gt=0, description="rownav: no GGA for this long at evaluation -> no_fix")


class DualGnss(_Section):
    """Eq. (dual-yaw), the midpoint construction and every dual gate."""

    baseline_m: float = Field(1.18, gt=0)
    baseline_tolerance_m: float = Field(0.05, gt=0)
    alpha_b_deg: float = Field(-90.0, description="CW offset robot forward -> ANT1->ANT2 (ANT2 left)")
    delta_chi_deg: float = Field(0.0, description="residual heading correction")
    pitch_sign: float = Field(1.0, description="-1 if the receiver reports pitch reversed")
    required_quality: int = 4
    max_diff_age_s: float = Field(3.0, gt=0)
    required_sol_status: str = "SOL_COMPUTED"
    required_pos_type: str = "NARROW_INT"
    max_heading_sd_deg: float = Field(1.0, gt=0)
    min_heading_sats: int = Field(6, ge=0)
    max_heading_age_s: float = Field(0.3, gt=0)
    max_skew_s: float = Field(0.2, gt=0)
    max_fix_age_s: float = Field(0.3, gt=0, description="rownav: no GGA for this long at evaluation -> no_fix")


class HeadingCheck(_Section):
    """Heading vs course-over-ground plausibility (rownav's own gate, not in the paper)."""

    enabled: bool = True
    min_speed_mps: float = Field(0.3, gt=0)
    max_yaw_rate_radps: float = Field(0.05, gt=0, description="'driving straight' below this")
    max_disagreement_deg: float = Field(10.0, gt=0)
    hold_s: float = Field(2.0, gt=0)
    min_baseline_m: float = Field(0.3, gt=0, description="course from fixes at least this far apart")


class Localization(_Section):
    source: Literal["single", "dual"] = "dual"
    datum: Datum = Datum()
    single: SingleGnssImu = SingleGnssImu()
    dual: DualGnss = DualGnss()
    heading_check: HeadingCheck = HeadingCheck()


# ---------------------------------------------------------------- safety chain


class Mux(_Section):
    """Command arbitration (Sec. Safety): priorities and per-source timeouts (0.5-1.0 s)."""

    keyboard_priority: int = 255
    safety_priority: int = 200
    default_priority: int = 20
    navigation_priority: int = 10
    keyboard_timeout_s: float = Field(0.5, ge=0.5, le=1.0)
    safety_timeout_s: float = Field(0.5, ge=0.5, le=1.0)
    default_timeout_s: float = Field(1.0, ge=0.5, le=1.0)
    navigation_timeout_s: float = Field(0.5, ge=0.5, le=1.0)


class Bridge(_Section):
    """Serial bridge: protective clamps and the 0.6 s watchdog checked every 0.1 s."""

    v_clamp_mps: float = Field(2.0, gt=0)
    w_clamp_radps: float = Field(1.5, gt=0)
    watchdog_s: float = Field(0.6, gt=0)
    watchdog_check_s: float = Field(0.1, gt=0)
    firmware_watchdog_s: float = Field(0.75, gt=0)
    can_rate_hz: float = Field(20.0, gt=0)


class Runs(_Section):
    """Appliance run policy (issue 4): dropouts, approach limit."""

    dropout_debounce_s: float = Field(1.0, ge=0, description="valid this long before continuing")
    dropout_pause_s: float = Field(10.0, gt=0, description="past this the run is paused")
    approach_limit_m: float = Field(30.0, gt=0, description="first waypoint farther -> 409")
    commit_timeout_s: float = Field(5.0, gt=0, description="wall s a segment commit may stay unconfirmed; then the run pauses")
    action_timeout_s: float = Field(5.0, gt=0, description="wall s an API call waits for the control loop's answer")


class Safety(_Section):
    mux: Mux = Mux()
    bridge: Bridge = Bridge()
    runs: Runs = Runs()


# ---------------------------------------------------------------- evaluation


class Evaluation(_Section):
    """Sec. Evaluation Design."""

    acquisition_corridor_m: float = Field(0.05, gt=0)
    acquisition_span_m: float = Field(2.0, gt=0)
    envelope_m: float = Field(0.20, gt=0, description="post-acquisition error envelope")
    percentile: float = Field(95.0, gt=0, lt=100)


# ---------------------------------------------------------------- hardware ports


class SerialPort(_Section):
    url: str = Field(..., description="device path, socket://host:port or loop://")
    baud: int = Field(115200, gt=0)
    reopen_backoff_min_s: float = Field(0.5, gt=0)
    reopen_backoff_max_s: float = Field(10.0, gt=0)


class Receivers(_Section):
    """Ports and message periods, per hardware set-up."""

    gnss: SerialPort = SerialPort(url="/dev/serial/by-id/usb-Emlid_ReachRS3-if02", baud=115200)
    imu: SerialPort = SerialPort(url="/dev/serial/by-id/usb-1a86_USB_Serial-if00-port0", baud=9600)
    um982: SerialPort = SerialPort(url="/dev/serial/by-id/usb-1a86_USB_Serial-if00-port0", baud=115200)
    feather: SerialPort = SerialPort(url="/dev/serial/by-id/usb-Adafruit_Feather_M4_CAN-if00", baud=115200)
    gnss_period_s: float = Field(0.1, gt=0, description="GGA / UNIHEADINGA at 10 Hz")
    imu_rate_hz: int = Field(20, gt=0, description="HWT905 configured output rate")
    configure_on_start: bool = True
    config_reply_timeout_s: float = Field(1.0, gt=0, description="wait this long for a receiver's command reply")


class Ntrip(_Section):
    """NTRIP client for UM982 corrections. Credentials: here or ROWNAV_NTRIP_USER/PASSWORD."""

    enabled: bool = False
    host: str = ""
    port: int = Field(2101, gt=0, lt=65536)
    mountpoint: str = ""
    username: str = ""
    password: str = Field("", repr=False)
    version: Literal[1, 2] = 2
    tls: bool = False
    gga_upload_period_s: float = Field(10.0, ge=0, description="0 disables GGA upload")
    socket_timeout_s: float = Field(10.0, gt=0)
    backoff_min_s: float = Field(1.0, gt=0)
    backoff_max_s: float = Field(30.0, gt=0)
    data_timeout_s: float = Field(5.0, gt=0)
    rtcm_queue_max_bytes: int = Field(65536, gt=0, description="corrections waiting for the UM982 port; oldest dropped, counted")


# ---------------------------------------------------------------- simulator (SIM.md)


class SimPlant(_Section):
    rate_hz: float = Field(200.0, ge=100)
    latency_s: float = 0.040
    tau_v_s: float = 0.20
    tau_w_s: float = 0.12
    accel_max_mps2: float = 1.0
    alpha_max_radps2: float = 2.0
    yaw_slip: float = 0.08
    lateral_drift_s: float = 0.02
    heading_disturbance_sd_degps: float = 0.2
    heading_disturbance_tau_s: float = 5.0
    chassis_v_max_mps: float = Field(2.0, gt=0, description="the chassis' own clamp")
    chassis_w_max_radps: float = Field(1.5, gt=0, description="the chassis' own clamp")
    auto_enabled: bool = Field(True, description="operator 'enables auto' (sim: automatic)")
    rpdo_timeout_s: float = Field(0.3, gt=0, description="AUTO_ACTIVE -> AUTO_READY when commands stop this long")


class SimSensors(_Section):
    gnss_white_sd_m: float = 0.005
    gnss_gm_sd_m: float = 0.004
    gnss_gm_tau_s: float = 60.0
    gnss_latency_s: float = 0.030
    float_sd_m: float = 0.15
    imu_yaw_sd_deg: float = 0.25
    imu_bias_rw_deg_per_sqrt_min: float = 0.3
    dual_heading_sd_deg: float = 0.10
    dual_pitch_sd_deg: float = 0.2
    # Mounting truth of the simulated robot (the front ends' calibration lives in localization.*).
    imu_mount_yaw_sign: float = Field(1.0, description="psi = sign*psi_imu + offset holds for the sim IMU")
    imu_mount_offset_deg: float = 90.0
    dual_alpha_b_deg: float = Field(-90.0, description="ANT1->ANT2 clockwise from forward (ANT2 left)")
    dual_baseline_m: float = Field(1.18, gt=0)
    dual_baseline_sd_m: float = Field(0.002, ge=0)
    imu_latency_s: float = Field(0.010, ge=0)
    imu_tilt_sd_deg: float = Field(0.05, ge=0)
    imu_accel_sd_mps2: float = Field(0.02, ge=0)
    imu_gyro_sd_degps: float = Field(0.05, ge=0)
    geoid_sep_m: float = Field(-34.0, description="GGA field 11; MSL altitude = h - separation")
    correction_period_s: float = Field(1.0, gt=0, description="RTCM arrival period seen in the diff age")
    diff_age_min_s: float = Field(0.4, ge=0)
    start_gps_week: int = Field(2400, ge=0)
    start_gps_tow_s: float = Field(302400.0, ge=0, lt=604800, description="GPS time at sim t = 0")
    gps_utc_leap_s: int = Field(18, ge=0)
    # Fault magnitudes (nav.sim.faults switches).
    bad_heading_sd_deg: float = Field(3.0, gt=0, description="heading 'bad': L1_INT, this sigma")
    wrong_baseline_m: float = Field(1.30, gt=0, description="baseline 'wrong': reported length")
    imu_yaw_jump_deg: float = 20.0
    garbage_burst_bytes: int = Field(48, ge=1)
    garbage_period_s: float = Field(0.5, gt=0)


class SimRun(_Section):
    """One ``rownav sim-eval`` run (app.simrun): the seeded start pose and the time limit.

    The robot starts behind the first waypoint (against the first target segment's direction),
    offset sideways and with a small heading error, so every run has an acquisition manoeuvre
    as in the paper; the signs of offset and heading error are drawn at random.
    """

    start_behind_min_m: float = Field(2.0, ge=0)
    start_behind_max_m: float = Field(3.0, ge=0)
    start_offset_min_m: float = Field(0.3, ge=0)
    start_offset_max_m: float = Field(0.5, ge=0)
    start_heading_min_deg: float = Field(1.0, ge=0)
    start_heading_max_deg: float = Field(4.0, ge=0)
    time_limit_margin_s: float = Field(60.0, ge=0, description="limit = route / (min_speed_ratio v_ref) + this")
    nmpc_wall_deadline: bool = Field(
        False, description="apply control.nmpc.deadline_ms on the wall clock in sim-eval (False: a run is a "
        "function of its seed; solves over the deadline are counted instead)")


class Sim(_Section):
    plant: SimPlant = SimPlant()
    sensors: SimSensors = SimSensors()
    run: SimRun = SimRun()
    start_lat_deg: float = 42.877020000
    start_lon_deg: float = -77.031150000
    start_yaw_rad: float = math.pi / 2
    start_h_m: float = Field(180.0, description="ellipsoidal height of the sim origin")
    seed: int = 0
    pose_save_period_s: float = Field(1.0, gt=0, description="rownav serve --sim: pose saved this often (sim s)")
    world_step_s: float = Field(0.01, gt=0, le=0.01, description="serve --sim: world advanced at least every this (sim s, >= 100 Hz)")
    max_clock_lead_s: float = Field(0.05, gt=0, description="serve --sim: the clock never runs further ahead of the world (sim s); host stalls are skipped")


# ---------------------------------------------------------------- server


class Server(_Section):
    host: str = "127.0.0.1"
    port: int = Field(8000, gt=0, lt=65536)
    viewer_port: int = Field(8080, ge=0, lt=65536)
    viewer_poll_hz: float = Field(10.0, gt=0, le=100, description="3-D view: status polls per second")
    viewer_trail_poses: int = Field(600, ge=2, description="3-D view: poses kept in the robot's trail")
    viewer_trail_step_m: float = Field(0.02, ge=0, description="3-D view: min travel between trail poses")
    viewer_plot_window_s: float = Field(30.0, gt=0, description="3-D view: e_y plot time window")
    viewer_max_labels: int = Field(200, ge=0, description="3-D view: waypoint index labels at most (evenly thinned)")
    db_path: str = "rownav.db"
    max_upload_bytes: int = Field(5_000_000, gt=0)
    login_max_failures: int = Field(5, ge=1)
    login_window_s: float = Field(60.0, gt=0)
    min_segment_m: float = Field(0.001, gt=0, description="consecutive waypoints closer: zero-length segment")
    db_busy_timeout_s: float = Field(5.0, gt=0, description="SQLite busy timeout")
    session_cookie_max_age_s: int = Field(30 * 86400, gt=0, description="browser login lifetime")
    min_token_chars: int = Field(16, ge=1, description="shorter ROWNAV_TOKEN refused off loopback")
    run_log_flush_s: float = Field(0.5, gt=0, description="run samples written to the DB and files at least this often (wall s)")
    gil_switch_interval_s: float = Field(0.001, gt=0, le=0.005, description="rownav serve: sys.setswitchinterval; "
                                         "a woken thread (the control loop) waits this long for the GIL a busy one holds")
    loop_rt_priority: int = Field(10, ge=0, le=99, description="rownav serve: SCHED_FIFO priority of the control-loop "
                                  "and bridge threads (Linux; needs CAP_SYS_NICE or LimitRTPRIO, else ordinary "
                                  "scheduling, shown as loop.sched); 0 = ordinary scheduling")


class Config(_Section):
    control: Control = Control()
    localization: Localization = Localization()
    safety: Safety = Safety()
    evaluation: Evaluation = Evaluation()
    receivers: Receivers = Receivers()
    ntrip: Ntrip = Ntrip()
    sim: Sim = Sim()
    server: Server = Server()
