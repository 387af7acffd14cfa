"""Sensor models (SIM.md table): noise statistics, mounting, status fields, faults, and the front
ends recovering the true pose from the world's messages."""

import math

import numpy as np
import pytest

from nav.config import Config
from nav.geo import GeoPoint, Projection, wrap
from nav.localization.factory import make_front_end
from nav.messages import Gga, ImuAngle, UniHeading
from nav.sim.faults import NOMINAL, FaultState, Faults
from nav.sim.sensors import Hwt905Sensor, Rs3Sensor, Um982Sensor
from nav.sim.world import SimWorld

CFG = Config()
ORIGIN = GeoPoint(CFG.sim.start_lat_deg, CFG.sim.start_lon_deg, CFG.sim.start_h_m)
PROJ = Projection(ORIGIN)


def enu_errors(msgs):
    """(east, north, up) of GGA messages in the origin's frame."""
    out = []
    for m in msgs:
        x, y = PROJ.to_enu(m.lat_deg, m.lon_deg)
        out.append((x, y, m.h_m - ORIGIN.h_m))
    return np.array(out)


def rs3_samples(n, seed=1, faults=NOMINAL, x=0.0, y=0.0):
    s = Rs3Sensor(CFG, PROJ, np.random.default_rng(seed))
    return [s.sample(0.1 * k, x, y, 0.0, faults) for k in range(n)]


def test_rs3_white_and_gauss_markov_noise():
    msgs = [m[0] for m in rs3_samples(30_000)]  # 3000 s: 50 GM correlation times
    e = enu_errors(msgs)
    d = np.diff(e, axis=0)
    # successive differences: 2 sigma_w^2 + 2 sigma_gm^2 (1 - a), a = exp(-0.1/60) -> white part
    white = d.std(axis=0) / math.sqrt(2.0)
    assert white[0] == pytest.approx(0.005, rel=0.05) and white[1] == pytest.approx(0.005, rel=0.05)
    assert white[2] == pytest.approx(0.010, rel=0.05)  # vertical 2x
    total = e.std(axis=0)  # sqrt(5^2 + 4^2) = 6.4 mm per horizontal axis
    assert total[0] == pytest.approx(0.0064, rel=0.25) and total[1] == pytest.approx(0.0064, rel=0.25)
    assert total[2] == pytest.approx(0.0128, rel=0.25)
    assert abs(e[:, 0].mean()) < 0.003 and abs(e[:, 1].mean()) < 0.003


def test_rs3_status_fields_and_utc():
    msgs = [m[0] for m in rs3_samples(600)]
    g = msgs[0]
    assert isinstance(g, Gga) and g.quality == 4 and g.t_s == pytest.approx(0.030)
    # sim t = 0 is GPS tow 302400 s; UTC = GPS - 18 s -> 302382 mod 86400 = 43182 s = 11:59:42
    assert g.utc_s == pytest.approx(43182.0)
    assert msgs[10].utc_s == pytest.approx(43183.0)
    assert all(14 <= m.sats <= 28 and 0.5 < m.hdop < 1.0 for m in msgs)
    ages = [m.diff_age_s for m in msgs]
    assert 0.4 <= min(ages) and max(ages) <= 1.4 + 1e-9  # 1 Hz corrections, 0.4 s minimum age
    assert g.alt_msl_m == pytest.approx(CFG.sim.start_h_m + 34.0, abs=0.05)  # h = MSL + (-34)


def test_rs3_faults():
    assert all(m == [] for m in rs3_samples(20, faults=FaultState(gnss="drop")))
    fl = [m[0] for m in rs3_samples(2000, faults=FaultState(gnss="float"))]
    assert {m.quality for m in fl} == {5}
    assert enu_errors(fl)[:, 0].std() == pytest.approx(0.15, rel=0.1)
    s = Rs3Sensor(CFG, PROJ, np.random.default_rng(0))
    ages = [s.sample(0.1 * k, 0, 0, 0, FaultState(diff_age="stale") if k >= 10 else NOMINAL)[0].diff_age_s for k in range(60)]
    assert ages[-1] == pytest.approx(ages[10] + 4.9, abs=1e-6)  # grows with time once corrections stop
    assert ages[-1] > 3.0


def um982_samples(n, psi=math.pi / 2, faults=NOMINAL, seed=2):
    s = Um982Sensor(CFG, PROJ, np.random.default_rng(seed))
    return [s.sample(0.1 * k, 0.0, 0.0, 0.0, psi, faults) for k in range(n)]


def test_um982_mounting_heading_and_noise():
    out = um982_samples(5000)  # robot at the origin facing north
    ggas = [o[0] for o in out]
    hs = [o[1] for o in out]
    assert isinstance(ggas[0], Gga) and isinstance(hs[0], UniHeading)
    assert ggas[0].t_s == hs[0].t_s  # one epoch leaves together
    # facing north, ANT2 1.18 m to the left (west) of ANT1: ANT1 is 0.59 m east of the midpoint
    e = enu_errors(ggas)
    assert e[:, 0].mean() == pytest.approx(0.59, abs=0.004) and e[:, 1].mean() == pytest.approx(0.0, abs=0.004)
    # chi = 0 (north), chi_b = chi + alpha_b = -90 = 270 deg
    heading = np.array([h.heading_deg for h in hs])
    assert heading.mean() == pytest.approx(270.0, abs=0.01)
    assert heading.std() == pytest.approx(0.10, rel=0.05)
    assert np.std([h.pitch_deg for h in hs]) == pytest.approx(0.2, rel=0.05)
    h = hs[0]
    assert (h.sol_status, h.pos_type) == ("SOL_COMPUTED", "NARROW_INT")
    assert abs(h.baseline_m - 1.18) < 0.01 and 0.09 < h.heading_sd_deg < 0.15 and h.sats_used >= 6
    assert (h.gps_week, h.gps_tow_ms) == (2400, 302400000)


def test_um982_faults():
    out = um982_samples(200, faults=FaultState(heading="bad"))
    hs = [o[1] for o in out]
    assert {h.pos_type for h in hs} == {"L1_INT"} and {h.sol_status for h in hs} == {"SOL_COMPUTED"}
    assert np.std([h.heading_deg for h in hs]) == pytest.approx(3.0, rel=0.15)
    assert all(h.heading_sd_deg >= 3.0 for h in hs)
    assert all(len(o) == 1 and isinstance(o[0], Gga) for o in um982_samples(5, faults=FaultState(heading="drop")))
    assert all(len(o) == 1 and isinstance(o[0], UniHeading) for o in um982_samples(5, faults=FaultState(gnss="drop")))
    wrong = um982_samples(5, faults=FaultState(baseline="wrong"))
    assert all(abs(o[1].baseline_m - 1.30) < 0.01 for o in wrong)


def imu_samples(n, psi, faults=NOMINAL, seed=4):
    s = Hwt905Sensor(CFG, np.random.default_rng(seed))
    return s, [s.sample(0.05 * k, psi, 0.0, 0.0, 0.0, faults) for k in range(n)]


def test_imu_mounting_quantisation_and_noise():
    # facing east (psi 0): eq. (imu-yaw) with m = 1, psi_off = 90 needs psi_imu = -90 deg
    s, out = imu_samples(20_000, 0.0)
    angles = [o[2] for o in out]
    assert isinstance(angles[0], ImuAngle) and angles[0].t_s == pytest.approx(0.010)
    yaw = np.array([a.yaw_deg for a in angles])
    lsb = 180.0 / 32768.0
    assert np.allclose(yaw / lsb, np.round(yaw / lsb), atol=1e-6)  # on the int16 grid
    assert abs(yaw[:200].mean() + 90.0) < 0.1
    white = np.diff(yaw).std() / math.sqrt(2.0)  # bias random walk adds only 0.0087 deg per step
    assert white == pytest.approx(0.25, rel=0.05)
    # bias random walk: 0.3 deg / sqrt(min) -> over 1000 s the bias sd is 0.3 sqrt(1000/60) = 1.22 deg;
    # one run is one draw, so check the increments' scale instead
    acc, gyr, ang = out[0]
    assert acc.az_mps2 == pytest.approx(9.8, abs=0.1) and gyr.wz_degps == pytest.approx(0.0, abs=0.3)


def test_imu_values_survive_the_frames_exactly():
    """Every simulated IMU value is on the grid the HWT905 decoder reads: bytes and values agree."""
    from drivers import hwt905  # a test may cross the floors; nav.sim itself may not

    s = Hwt905Sensor(CFG, np.random.default_rng(3))
    msgs = [m for k in range(400) for m in s.sample(0.05 * k, 0.3, 1.0, 0.05, 0.2, NOMINAL)]
    assert len(msgs) == 1200
    for m in msgs:
        assert hwt905.decode_frame(hwt905.encode(m), m.t_s) == m


def test_imu_bias_random_walk_scale():
    finals = []
    for seed in range(60):
        s, _ = imu_samples(1200, 0.0, seed=seed)  # 60 s
        finals.append(s.bias_deg)
    assert np.std(finals) == pytest.approx(0.3, rel=0.25)  # 0.3 deg after one minute


def test_imu_faults():
    _, out = imu_samples(5, 0.0, faults=FaultState(imu="drop"))
    assert all(o == [] for o in out)
    _, ok = imu_samples(50, 0.0)
    _, jump = imu_samples(50, 0.0, faults=FaultState(imu_yaw="jump"))
    diff = np.array([j[2].yaw_deg - o[2].yaw_deg for j, o in zip(jump, ok)])
    assert np.allclose(diff, 20.0, atol=0.01)


def test_faults_schedule_and_scenario():
    f = Faults([{"at_s": 10, "for_s": 5, "gnss": "float"}, {"at_s": 12, "for_s": 1, "gnss": "drop", "imu": "drop"}])
    assert f.active(9.99) == NOMINAL
    assert f.active(10.0).gnss == "float" and f.active(12.5).gnss == "drop" and f.active(12.5).imu == "drop"
    assert f.active(13.0).gnss == "float" and f.active(13.0).imu == "ok"
    assert f.active(15.0) == NOMINAL
    f.set(heading="bad")
    assert f.active(11.0).heading == "bad" and f.active(11.0).gnss == "float"
    with pytest.raises(ValueError, match="unknown fault switch 'gps'"):
        f.set(gps="drop")
    with pytest.raises(ValueError, match="allowed: ok, drop, float"):
        f.set(gnss="off")
    with pytest.raises(ValueError, match="scenario entry 0: missing 'for_s'"):
        Faults([{"at_s": 1, "gnss": "drop"}])


def _truth_and_states(source, seed, seconds=60.0, w_radps=0.0):
    cfg = Config.model_validate({"localization": {"source": source}})
    world = SimWorld(cfg, seed=seed)
    fe = make_front_end(cfg)
    truth_at = {}
    errs = []
    lat = cfg.sim.sensors.gnss_latency_s
    for k in range(int(seconds * 10)):
        t = k * 0.1
        for em in world.advance_until(t):
            fe.feed(em.msg)
        truth_at[k] = world.truth()
        world.command(1.0, w_radps, t)
        for em in world.advance_until(t + 0.05):
            fe.feed(em.msg)
        s = fe.state(t + 0.05)
        if s is not None and k > 30:
            assert s.valid, s.reasons
            tr = truth_at[round((s.t_s - lat) / 0.1)]  # the truth at the state's epoch
            # the front end's datum is the first fix: within ~2 cm of the world's origin
            d = fe.datum.datum
            dx, dy = PROJ.to_enu(d.lat_deg, d.lon_deg)
            errs.append((s.x_m + dx - tr.x_m, s.y_m + dy - tr.y_m, math.degrees(wrap(s.psi_rad - tr.psi_rad))))
    return np.array(errs)


@pytest.mark.parametrize("source, pos_sd_m, yaw_tol_deg", [("single", 0.0064, 1.5), ("dual", 0.0064, 0.5)])
def test_front_ends_recover_the_true_pose(source, pos_sd_m, yaw_tol_deg):
    e = _truth_and_states(source, seed=11)
    rms = np.sqrt((e[:, :2] ** 2).mean(axis=0))
    assert np.all(rms < 2.5 * pos_sd_m), rms  # within the noise (plus the datum's own error)
    assert np.abs(e[:, 2]).max() < yaw_tol_deg
    assert abs(e[:, 2].mean()) < yaw_tol_deg / 2
