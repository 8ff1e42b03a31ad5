"""Synthesis, loading of every source type, the bundled bags' statistics and the CSV import."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from helpers import truth, write_imu_bag, write_odom_bag, write_pose_bag  # noqa: E402

from usv_motion_player import import_csv, make_bags
from usv_motion_player.bag_io import BagError
from usv_motion_player.base_motion import load_base_motion
from usv_motion_player.waves import (GRAVITY, ImuNoise, Vessel, heave_pitch_rao, imu_from_motion, jonswap,
                                     quat_to_matrix)

ROOT = Path(__file__).resolve().parents[3]
# shared/ sits beside the repository (here and in CI).
NBP = ROOT.parent / "shared" / "data" / "vessel_motion" / "nbp1406_seapath" / "NBP1406_seap_attitude.csv"


def test_jonswap_integrates_to_hs():
    w = np.linspace(0.05, 20, 200000)
    for hs, tp, g in ((1.0, 6.0, 3.3), (0.1, 2.0, 1.0)):
        m0 = np.trapezoid(jonswap(w, hs, tp, g), w)
        assert 4 * math.sqrt(m0) == pytest.approx(hs, rel=0.03)


def test_raos_long_wave_limits():
    h, p = heave_pitch_rao(np.array([0.05]), Vessel(), math.pi)
    assert h[0] == pytest.approx(1.0, abs=0.02)  # long waves: the hull follows the surface
    assert p[0] == pytest.approx(0.05**2 / 9.81, rel=0.05)  # and its slope k


def test_velocity_and_acceleration_are_derivatives_of_pose():
    m = truth(10.0, rate=1000.0)
    dt = 1e-3
    R = quat_to_matrix(m.quat)
    dp = np.gradient(m.p, dt, axis=0)
    v_world = np.einsum("nij,nj->ni", R, m.v_body)
    assert np.abs(dp - v_world)[5:-5].max() < 1e-3 * np.abs(v_world).max()
    dv = np.gradient(v_world, dt, axis=0)
    assert np.abs(dv - m.a_world)[5:-5].max() < 2e-3 * np.abs(m.a_world).max()
    # body rates: R' = R [w]x
    dR = np.gradient(R, dt, axis=0)
    W = np.einsum("nji,njk->nik", R, dR)
    w_num = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
    assert np.abs(w_num - m.w_body)[5:-5].max() < 1e-3 * np.abs(m.w_body).max()
    dw = np.gradient(m.w_body, dt, axis=0)
    assert np.abs(dw - m.dw_body)[5:-5].max() < 2e-3 * np.abs(m.dw_body).max()


def test_imu_specific_force_and_noise():
    m = truth(20.0)
    clean = imu_from_motion(m, 100.0, ImuNoise().scaled(0.0), 1)
    R = quat_to_matrix(m.quat)
    assert np.allclose(np.einsum("nij,nj->ni", R, clean.accel), m.a_world - GRAVITY)
    noisy = imu_from_motion(m, 100.0, ImuNoise(), 1)
    err = noisy.gyro - m.w_body
    assert 0 < np.std(err) < 0.01
    assert np.array_equal(noisy.gyro, imu_from_motion(m, 100.0, ImuNoise(), 1).gyro)  # seeded


def test_pose_bag_loads_and_samples(tmp_path):
    m = truth(10.0)
    write_pose_bag(tmp_path / "b", m)
    tr = load_base_motion(tmp_path / "b")
    assert tr.source == "pose+twist+accel" and tr.t.size == m.t.size
    assert np.allclose(tr.p, m.p) and np.allclose(tr.a_body, m.a_body)
    s = tr.sample(np.array([1.005]))
    assert np.allclose(s["p"][0], (m.p[100] + m.p[101]) / 2)
    assert np.linalg.norm(s["quat"][0]) == pytest.approx(1.0)
    # sim-time mapping with offset, rate and loops (continuous)
    assert tr.to_sim_time(3.0, start_offset=1.0, rate=2.0) == pytest.approx(1.0)
    P = tr.loop_period(1.0)
    assert P == pytest.approx(9.0)
    assert tr.bag_time(P + 0.5, start_offset=1.0, loop=True) == pytest.approx(1.5)


def test_pose_only_is_differentiated_smoothly(tmp_path):
    m = truth(20.0)
    write_pose_bag(tmp_path / "b", m, twist=False)
    tr = load_base_motion(tmp_path / "b")
    assert tr.source == "pose"
    core = slice(100, -100)
    for got, want in ((tr.v_body, m.v_body), (tr.w_body, m.w_body), (tr.a_body, m.a_body)):
        assert np.sqrt(np.mean((got - want)[core] ** 2)) < 0.05 * np.std(want) + 1e-6


def test_bad_samples_skipped_and_counted(tmp_path):
    m = truth(5.0)
    write_pose_bag(tmp_path / "b", m, nan_at={10, 20}, backwards_at={50})
    tr = load_base_motion(tmp_path / "b")
    assert tr.skipped == {"non_finite": 2, "stamp_not_increasing": 1}
    assert tr.t.size == m.t.size - 3 and np.all(np.diff(tr.t) > 0)


def test_imu_only_bag(tmp_path):
    m = truth(120.0, seed=7)
    write_imu_bag(tmp_path / "i", m)
    tr = load_base_motion(tmp_path / "i")
    assert tr.topic == "/sensors/imu" and np.all(tr.p == 0)
    ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(tr.quat * m.quat, axis=1)), 0, 1)) * 2)
    assert ang.max() < 2.0
    hp = load_base_motion(tmp_path / "i", imu_translation="highpass")
    mid = slice(3000, -3000)  # the heave filter settles in ~1/fc at each end
    err = hp.p[mid, 2] - m.p[mid, 2]
    assert np.std(err) < 0.1 * np.std(m.p[:, 2])


def test_odometry_bag_drift_removed(tmp_path):
    m = truth(60.0)
    write_odom_bag(tmp_path / "o", m)
    tr = load_base_motion(tmp_path / "o")
    assert tr.source.startswith("odometry")
    eul = tr.euler()
    assert abs(np.mean(eul[:, 2])) < 0.01  # mean heading removed
    assert np.std(tr.p[:, 2] - m.p[:, 2]) < 0.05 * np.std(m.p[:, 2]) + 0.01
    assert np.abs(np.mean(tr.p[:, :2], axis=0)).max() < 0.05
    raw = load_base_motion(tmp_path / "o", odom_remove_drift=False)
    assert np.ptp(raw.p[:, 0]) > 50


def test_no_usable_topic(tmp_path):
    from std_msgs.msg import Float64MultiArray
    from usv_motion_player.bag_io import BagWriter

    with BagWriter(tmp_path / "x") as w:
        w.write("/x", 1, Float64MultiArray())
    with pytest.raises(BagError, match="no usable base-motion topic"):
        load_base_motion(tmp_path / "x")
    with pytest.raises(BagError, match="not in the bag"):
        load_base_motion(tmp_path / "x", base_topic="/nope")


def test_bundled_bags_match_readme_and_sea_state_ranges():
    readme = (ROOT / "bags" / "README.md").read_text()
    table = make_bags.parse_statistics_table(readme)
    assert set(table) == set(make_bags.SCENARIOS)
    for name, sea in make_bags.SCENARIOS.items():
        stats = make_bags.bag_statistics(ROOT / "bags" / name)
        for k in make_bags.STAT_COLUMNS:
            assert stats[k] == pytest.approx(table[name][k], rel=2e-3, abs=2e-3), (name, k)
        rng = make_bags.SS_RANGES[name]
        assert rng["Hs"][0] <= sea.waves[0].Hs <= rng["Hs"][1]
        assert rng["Tp"][0] <= sea.waves[0].Tp <= rng["Tp"][1]
        for k in ("heave_2sigma", "roll_2sigma", "pitch_2sigma"):
            assert rng[k][0] <= stats[k] <= rng[k][1], (name, k, stats[k])
        assert (ROOT / "bags" / name / "metadata.yaml").is_file()
        assert len(list((ROOT / "bags" / name).glob("*.mcap"))) == 1
        assert (ROOT / "bags" / name).stat().st_size < 10e6
    assert "import_csv" in readme


def test_make_bags_is_deterministic_and_seeded(tmp_path):
    args = ["--duration", "3", "--scenario", "inner_bay_ss1"]
    assert make_bags.main(args + ["--out", str(tmp_path / "a")]) == 0
    assert make_bags.main(args + ["--out", str(tmp_path / "b")]) == 0
    assert make_bags.main(args + ["--out", str(tmp_path / "c"), "--seed", "2"]) == 0
    fa, fb, fc = (next((tmp_path / x / "inner_bay_ss1").glob("*.mcap")).read_bytes() for x in "abc")
    assert fa == fb and fa != fc
    assert make_bags.parse_statistics_table((tmp_path / "a" / "README.md").read_text())


@pytest.mark.skipif(not NBP.is_file(), reason="shared NBP1406 data not present")
def test_nbp1406_csv_import(tmp_path):
    args = [str(NBP), "--out", str(tmp_path / "nbp"), "--time-col", "unix_time_s", "--roll-col", "roll_deg",
            "--pitch-col", "pitch_deg", "--yaw-col", "heading_deg", "--heave-col", "heave_m", "--rate", "10"]
    assert import_csv.main(args) == 0
    tr = load_base_motion(tmp_path / "nbp")
    raw = np.genfromtxt(NBP, delimiter=",", names=True)
    s = make_bags.motion_statistics(tr)
    # README of the data: roll std ~0.6 deg, pitch ~1.8 deg, heave ~1.1 m; swell periods ~10-14 s
    assert s["roll_std"] == pytest.approx(np.std(raw["roll_deg"]), rel=0.1)
    assert s["pitch_std"] == pytest.approx(np.std(raw["pitch_deg"]), rel=0.1)
    assert s["heave_std"] == pytest.approx(np.std(raw["heave_m"]), rel=0.1)
    assert 8 < s["heave_Tpeak"] < 15
    # conventions: heave positive down -> z = -heave; pitch bow up -> ours (bow down) negative
    z_at = np.interp(raw["unix_time_s"] - raw["unix_time_s"][0], tr.t, tr.p[:, 2])
    assert np.corrcoef(z_at, raw["heave_m"])[0, 1] < -0.95
    pitch_at = np.interp(raw["unix_time_s"] - raw["unix_time_s"][0], tr.t, np.degrees(tr.euler()[:, 1]))
    assert np.corrcoef(pitch_at, raw["pitch_deg"])[0, 1] < -0.95
    # derivatives are smooth: accelerations stay physical (no noise amplification from 1 Hz quantised data)
    assert np.abs(tr.a_body).max() < 3.0


def test_csv_bad_input(tmp_path, capsys):
    p = tmp_path / "x.csv"
    p.write_text("t,roll,pitch\n0,1,1\n1,nan,1\n2,1,x\n3,2,2\n4,1,1\n5,0,0\n6,1,1\n7,2,2\n")
    assert import_csv.main([str(p), "--out", str(tmp_path / "o")]) == 1  # no column 'time'
    assert "no column 'time'" in capsys.readouterr().err
    assert import_csv.main([str(p), "--out", str(tmp_path / "o"), "--time-col", "t"]) == 0
    assert "skipped 2 bad rows" in capsys.readouterr().err


def test_check_bag_reads_only_the_summary_and_refuses_what_cannot_be_a_base_motion(tmp_path):
    from usv_motion_player.base_motion import check_bag

    bag = tmp_path / "pose"
    write_pose_bag(bag, truth(1.0, 10.0), rate=10.0)
    assert check_bag(bag) == ("/usv/pose", "geometry_msgs/PoseStamped")
    one = tmp_path / "one"
    write_pose_bag(one, truth(0.1, 10.0), rate=10.0)  # a single sample
    with pytest.raises(BagError, match="has 1 samples"):
        check_bag(one)
    with pytest.raises(BagError, match="no such file"):
        check_bag(tmp_path / "missing")
    with pytest.raises(BagError, match="not in the bag"):
        check_bag(bag, base_topic="/nope")
