# rownav example configuration: Emlid Reach RS3 (NMEA GGA) + WitMotion HWT905 yaw.
# Every port, baud rate, mounting value and gate of this set-up, at the paper's values. Replace the
# REPLACE parts of the port paths with yours (ls -l /dev/serial/by-id/). Values not listed keep the
# defaults of nav/config.py (controllers: the paper's Table 2). See docs/HARDWARE.md.
localization:
  source: single
  datum:
    mode: first_fix
    lat_deg: null
    lon_deg: null
    h_m: 0.0
  single:
    yaw_sign: 1.0
    yaw_offset_deg: 90.0
    max_skew_s: 0.25
    required_quality: 4
    max_imu_age_s: 0.25
    max_fix_age_s: 0.25
  heading_check:
    enabled: true
    min_speed_mps: 0.3
    max_yaw_rate_radps: 0.05
    max_disagreement_deg: 10.0
    hold_s: 2.0
    min_baseline_m: 0.3
receivers:
  gnss:
    url: /dev/serial/by-id/usb-Emlid_ReachRS3_REPLACE-if02
    baud: 115200
    reopen_backoff_min_s: 0.5
    reopen_backoff_max_s: 10.0
  imu:
    url: /dev/serial/by-id/usb-1a86_USB_Serial_REPLACE_IMU-if00-port0
    baud: 9600
    reopen_backoff_min_s: 0.5
    reopen_backoff_max_s: 10.0
  feather:
    url: /dev/serial/by-id/usb-Adafruit_Feather_M4_CAN_REPLACE-if00
    baud: 115200
    reopen_backoff_min_s: 0.5
    reopen_backoff_max_s: 10.0
  gnss_period_s: 0.1
  imu_rate_hz: 20
  configure_on_start: true
  config_reply_timeout_s: 1.0
safety:
  mux:
    keyboard_priority: 255
    safety_priority: 200
    default_priority: 20
    navigation_priority: 10
    keyboard_timeout_s: 0.5
    safety_timeout_s: 0.5
    default_timeout_s: 1.0
    navigation_timeout_s: 0.5
  bridge:
    v_clamp_mps: 2.0
    w_clamp_radps: 1.5
    watchdog_s: 0.6
    watchdog_check_s: 0.1
    firmware_watchdog_s: 0.75
    can_rate_hz: 20.0
  runs:
    dropout_debounce_s: 1.0
    dropout_pause_s: 10.0
    approach_limit_m: 30.0
    commit_timeout_s: 5.0
    action_timeout_s: 5.0
ntrip:
  enabled: false
