"""Tests of the Python module: the bundled real recording, round trips
against the command-line tool's files, the thin wrappers, and refusals.

Run by ctest (python_test), which sets PYTHONPATH to the built module and
FIELDCAL_BINARY to the tool."""
import json
import os
import subprocess
import threading
import time

import numpy as np
import pytest

import fieldcal

SOURCE_DIR = os.environ.get(
    "FIELDCAL_SOURCE_DIR",
    os.path.join(os.path.dirname(__file__), "..", ".."))
BINARY = os.environ.get("FIELDCAL_BINARY")
D1 = os.path.join(SOURCE_DIR, "data", "nexus5", "calib_mag_Nexus5_d1")
# The local field and gravity (data/nexus5/README.md), as README command 1.
FIELD, GRAVITY = 47.06, 9.80665

needs_tool = pytest.mark.skipif(BINARY is None, reason="FIELDCAL_BINARY unset")


def load_d1():
    return fieldcal.load_recording(
        os.path.join(D1, "magnetometer.txt"),
        os.path.join(D1, "accelerometer.txt"),
        mag_columns="1,2,3", acc_columns="1,2,3", time_column="0")


def run_tool(*args):
    subprocess.run([BINARY, *args], check=True, stdout=subprocess.DEVNULL)


def tool_input_flags():
    return ["--input", os.path.join(D1, "magnetometer.txt"),
            "--acc_input", os.path.join(D1, "accelerometer.txt"),
            "--mag_columns", "1,2,3", "--acc_columns", "1,2,3",
            "--time_column", "0"]


@pytest.fixture(scope="module")
def d1():
    recording = load_d1()
    return recording, fieldcal.calibrate(**recording, field_norm=FIELD,
                                         gravity_norm=GRAVITY)


def test_loader_reads_both_streams_at_their_own_rates():
    recording = load_d1()
    assert recording["mag"].shape == (1391, 3)
    assert recording["acc"].shape == (5637, 3)
    assert recording["mag_times"].shape == (1391,)
    assert recording["acc_times"].shape == (5637,)
    np.testing.assert_array_equal(recording["mag"][0],
                                  [80.60455, -91.46271, 375.7431])
    one_file = fieldcal.load_recording(os.path.join(D1, "magnetometer.txt"),
                                       mag_columns="1,2,3",
                                       acc_columns="4,5,6")
    assert one_file["mag_times"] is None and one_file["acc_times"] is None
    assert one_file["acc"].shape == (1391, 3)


def test_loader_warns_of_the_rows_it_drops(tmp_path):
    path = tmp_path / "back.csv"
    path.write_text("t,mx,my,mz,ax,ay,az\n0,1,0,0,0,0,1\n1,2,0,0,0,0,1\n"
                    "0.5,9,0,0,0,0,1\n2,3,0,0,0,0,1\n")
    with pytest.warns(UserWarning, match="1 rows dropped to keep the times increasing"):
        recording = fieldcal.load_recording(str(path), time_column="t")
    np.testing.assert_array_equal(recording["mag_times"], [0, 1, 2])
    with pytest.raises(ValueError, match="back.csv:4: time 0.5 s is not after 1 s"):
        fieldcal.load_recording(str(path), time_column="t", strict_time=True)


def test_real_recording_obeys_physics(d1):
    recording, cal = d1
    assert cal.method == "joint" and cal.gauge == "mag_upper"
    # One field everywhere: the calibrated norm's spread is small and its
    # mean the local field.
    field = np.linalg.norm(cal.apply(mag=recording["mag"]), axis=1)
    assert field.std() / field.mean() < 0.02
    assert abs(field.mean() - FIELD) < 0.01 * FIELD
    assert cal.diagnosis["consistency"]["field_norm_spread"] <= 0.015
    # A factory-calibrated accelerometer in m/s^2: scales (the row norms of
    # K^-1, raw units per output unit) near 1, and gravity on average.
    scales = np.linalg.norm(np.linalg.inv(cal.acc.K), axis=1)
    assert np.all(np.abs(scales - 1) < 0.05), scales
    gravity = np.linalg.norm(cal.apply(acc=recording["acc"]), axis=1)
    assert abs(np.median(gravity) - GRAVITY) < 0.05 * GRAVITY
    # The hard iron is about nine times the field (data/nexus5/README.md).
    assert 5 * FIELD < np.linalg.norm(cal.mag.b) < 12 * FIELD
    assert len(cal.names) == 22 and cal.covariance.shape == (22, 22)
    np.testing.assert_allclose(cal.covariance, cal.covariance.T, rtol=1e-12,
                               atol=1e-12 * np.abs(cal.covariance).max())
    assert np.all(np.linalg.eigvalsh(cal.covariance) > 0)
    assert cal.diagnosis["verdict"] in ("good", "usable", "poor")


@needs_tool
def test_the_same_file_as_the_tool(d1, tmp_path):
    _, cal = d1
    path = tmp_path / "tool.json"
    run_tool("calibrate", *tool_input_flags(), "--field_norm", str(FIELD),
             "--gravity_norm", str(GRAVITY), "--output", str(path))
    text = path.read_text()
    assert cal.to_json() == text
    read = fieldcal.Calibration.from_json(text)
    for sensor in ("mag", "acc"):
        np.testing.assert_array_equal(getattr(read, sensor).K,
                                      getattr(cal, sensor).K)
        np.testing.assert_array_equal(getattr(read, sensor).b,
                                      getattr(cal, sensor).b)
    np.testing.assert_array_equal(read.covariance, cal.covariance)
    assert read.names == cal.names
    assert read.diagnosis == cal.diagnosis


@needs_tool
def test_the_tool_applies_a_file_from_python(d1, tmp_path):
    recording, cal = d1
    path = tmp_path / "python.json"
    path.write_text(cal.to_json())
    out = tmp_path / "calibrated.csv"
    run_tool("apply", "--calibration", str(path), *tool_input_flags(),
             "--output", str(out))
    table = np.genfromtxt(out, delimiter=",", names=True)  # 10 digits
    # The tool keeps the magnetometer samples within the accelerometer's
    # span (the last 3 here) and interpolates the accelerometer to them.
    t = recording["mag_times"]
    kept = (t >= recording["acc_times"][0]) & (t <= recording["acc_times"][-1])
    np.testing.assert_allclose(table["t"], t[kept], rtol=1e-9)
    acc = np.column_stack([np.interp(t[kept], recording["acc_times"],
                                     recording["acc"][:, k]) for k in range(3)])
    mag_v, acc_v = cal.apply(mag=recording["mag"][kept], acc=acc)
    tool_mag = np.column_stack([table[c] for c in ("mx", "my", "mz")])
    tool_acc = np.column_stack([table[c] for c in ("ax", "ay", "az")])
    np.testing.assert_allclose(tool_mag, mag_v, rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(tool_acc, acc_v, rtol=1e-9, atol=1e-8)


def test_any_array_layout_gives_the_same_calibration(d1):
    recording, cal = d1
    mag = recording["mag"]
    fortran = dict(recording, mag=np.asfortranarray(mag),
                   acc=np.asfortranarray(recording["acc"]))
    strided = dict(recording, mag=np.hstack([mag, mag])[:, :3])  # rows 6 apart
    assert not strided["mag"].flags.c_contiguous
    for layout in (fortran, strided):
        other = fieldcal.calibrate(**layout, field_norm=FIELD,
                                   gravity_norm=GRAVITY)
        assert other.to_json() == cal.to_json()
    np.testing.assert_array_equal(cal.apply(mag=mag[::-1]),
                                  cal.apply(mag=mag)[::-1])


def values(cal, names):
    """The values of the parameters `names` (as Calibration.names) of cal."""
    out = []
    for name in names:
        sensor, key = name.split(".") if "." in name else (None, name)
        if key == "angle_rad":
            out.append(np.radians(cal.angle_deg))
        elif key[0] == "K":
            out.append(getattr(cal, sensor).K[int(key[1]), int(key[2])])
        else:
            out.append(getattr(cal, sensor).b[int(key[1])])
    return np.array(out)


def test_simulated_truth_lies_within_the_covariance():
    sim = fieldcal.simulate(samples=2000, seed=3)
    assert sim["mag"].shape == (2000, 3) and sim["attitudes"].shape == (2000, 4)
    cal = fieldcal.calibrate(sim["mag"], sim["acc"], num_threads=1)
    truth = sim["truth"]
    assert truth.method == "truth" and truth.names == []
    error = values(cal, cal.names) - values(truth, cal.names)
    nees = error @ np.linalg.solve(cal.covariance, error)
    assert nees < 48.3  # the 99.9 % quantile of chi-square with 22 dof
    bound = fieldcal.crlb(truth, sim["attitudes"], mag_noise=sim["mag_noise"],
                          acc_noise=sim["acc_noise"])
    assert bound["names"] == cal.names
    # The joint is near the bound at this noise and sample count.
    ratio = np.trace(cal.covariance) / np.trace(bound["covariance"])
    assert 0.8 < ratio < 1.5, ratio


@needs_tool
def test_simulate_and_crlb_match_the_tool(tmp_path):
    sim_csv, truth_json = tmp_path / "sim.csv", tmp_path / "truth.json"
    bound_json = tmp_path / "bound.json"
    run_tool("simulate", "--samples", "300", "--seed", "5", "--output",
             str(sim_csv), "--truth_output", str(truth_json))
    run_tool("crlb", "--truth", str(truth_json), "--input", str(sim_csv),
             "--output", str(bound_json))
    sim = fieldcal.simulate(samples=300, seed=5)
    assert sim["truth"].to_json() == truth_json.read_text()
    table = np.genfromtxt(sim_csv, delimiter=",", names=True)
    np.testing.assert_array_equal(
        np.column_stack([table[c] for c in ("mx", "my", "mz")]), sim["mag"])
    bound = fieldcal.crlb(sim["truth"], sim["attitudes"],
                          mag_noise=sim["mag_noise"], acc_noise=sim["acc_noise"])
    tool = json.loads(bound_json.read_text())
    assert bound["names"] == tool["names"]
    np.testing.assert_allclose(bound["covariance"], tool["covariance"],
                               rtol=1e-12, atol=0)


def without_timing(value):
    if isinstance(value, dict):
        return {k: without_timing(v) for k, v in value.items()
                if "seconds" not in k}
    if isinstance(value, list):
        return [without_timing(v) for v in value]
    return value


@needs_tool
def test_monte_carlo_matches_the_tool(tmp_path):
    out = tmp_path / "mc.json"
    run_tool("montecarlo", "--scenario", "tilt45", "--runs", "3", "--samples",
             "200", "--methods", "two_step,joint", "--num_threads", "1",
             "--output", str(out))
    mc = fieldcal.monte_carlo("tilt45", runs=3, samples=200,
                              methods=["two_step", "joint"], num_threads=1)
    assert mc["methods"][1]["runs_ok"] == 3
    assert without_timing(mc) == without_timing(json.loads(out.read_text()))


def test_the_gil_is_released_during_a_solve():
    sim = fieldcal.simulate(samples=8000, seed=2)
    solve = threading.Thread(target=lambda: fieldcal.calibrate(
        sim["mag"], sim["acc"], method="ml", num_threads=1))
    start = time.monotonic()
    solve.start()
    ticks = 0
    while solve.is_alive():
        ticks += 1
        time.sleep(0.001)
    seconds = time.monotonic() - start
    solve.join()
    # Held, the loop would wait for the whole solve between two ticks.
    assert seconds > 0.1 and ticks > 20, (seconds, ticks)


def test_invalid_input_raises_value_error_with_the_library_message():
    sim = fieldcal.simulate(samples=300, seed=1)
    mag, acc = sim["mag"], sim["acc"]
    with pytest.raises(ValueError, match="field_norm"):
        fieldcal.calibrate(mag, acc, field_norm=-1.0)
    with pytest.raises(ValueError, match="unknown gauge 'foo'"):
        fieldcal.calibrate(mag, acc, gauge="foo")
    with pytest.raises(ValueError, match="unknown method 'fancy'"):
        fieldcal.calibrate(mag, acc, method="fancy")
    with pytest.raises(ValueError, match="mag_noise must be positive"):
        fieldcal.calibrate(mag, acc, mag_noise=0.0)
    with pytest.raises(ValueError, match="unknown mag_model 'round'"):
        fieldcal.calibrate(mag, acc, mag_model="round")
    with pytest.raises(ValueError, match="too few|at least"):
        fieldcal.calibrate(mag[:5], acc[:5])
    with pytest.raises(ValueError, match="row by row"):
        fieldcal.calibrate(mag, acc[:-1])
    t = np.arange(300) * 0.01
    with pytest.raises(ValueError, match="mag: time 0.01 s .reading 2. is not after"):
        fieldcal.calibrate(mag, acc, mag_times=np.where(t == 0.02, 0.01, t))
    with pytest.raises(ValueError, match="no times to align"):
        fieldcal.calibrate(mag, acc, acc_times=t)
    with pytest.raises(ValueError, match="no time overlap"):
        fieldcal.calibrate(mag, acc, mag_times=t, acc_times=t + 100)
    with pytest.raises(ValueError, match="magnetometer"):
        fieldcal.Calibration.from_json("{}")
    with pytest.raises(ValueError, match="not a JSON object"):
        fieldcal.Calibration.from_json("[1, 2")
    with pytest.raises(OSError, match="cannot"):
        fieldcal.load_recording("/nonexistent/mag.txt")


def test_unknown_or_mistyped_options_are_named():
    sim = fieldcal.simulate(samples=300, seed=1)
    with pytest.raises(TypeError, match="unexpected keyword arguments: magnoise, speed"):
        fieldcal.calibrate(sim["mag"], sim["acc"], magnoise=0.1, speed=2)
    with pytest.raises(TypeError, match="mag_noise must be a number, got str"):
        fieldcal.calibrate(sim["mag"], sim["acc"], mag_noise="0.1")
    with pytest.raises(TypeError, match="samples must be an integer"):
        fieldcal.simulate(samples=2.5)
    with pytest.raises(TypeError, match="unexpected keyword argument: sample"):
        fieldcal.simulate(sample=100)
    with pytest.raises(ValueError, match="--samples must be between"):
        fieldcal.simulate(samples=0)
    with pytest.raises(TypeError, match="unexpected keyword argument: run"):
        fieldcal.monte_carlo(run=3)


def test_failed_fits_raise_runtime_error():
    # Every reading on one circle: no ellipsoid is determined.
    angle = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(400)])
    acc = np.tile([0.0, 0.0, 1.0], (400, 1)) + 0.01 * circle
    with pytest.raises(RuntimeError):
        fieldcal.calibrate(circle, acc)


def test_arrays_of_the_wrong_shape_or_dtype_are_refused():
    sim = fieldcal.simulate(samples=300, seed=1)
    mag, acc = sim["mag"], sim["acc"]
    with pytest.raises(ValueError, match=r"mag must have shape \(N, 3\); got shape \(300, 4\)"):
        fieldcal.calibrate(np.hstack([mag, mag[:, :1]]), acc)
    with pytest.raises(ValueError, match=r"acc must have shape \(N, 3\); got shape \(900,\)"):
        fieldcal.calibrate(mag, acc.ravel())
    with pytest.raises(TypeError, match="mag must be a numpy array of float64.*dtype float32"):
        fieldcal.calibrate(mag.astype(np.float32), acc)
    with pytest.raises(TypeError, match="acc must be a numpy array of float64.*got list"):
        fieldcal.calibrate(mag, acc.tolist())
    with pytest.raises(ValueError, match=r"mag_times must have shape \(N,\)"):
        fieldcal.calibrate(mag, acc, mag_times=np.zeros((300, 1)))
    cal = fieldcal.calibrate(mag, acc)
    with pytest.raises(ValueError, match="give mag=, acc= or both"):
        cal.apply()
    with pytest.raises(TypeError, match="mag must be a numpy array of float64"):
        cal.apply(mag=mag.astype(np.int64))
    with pytest.raises(ValueError, match="noise levels must be positive"):
        fieldcal.crlb(sim["truth"], sim["attitudes"], mag_noise=0.0,
                      acc_noise=0.01)
    with pytest.raises(ValueError, match=r"attitudes must have shape \(N, 4\)"):
        fieldcal.crlb(sim["truth"], sim["attitudes"][:, :3], mag_noise=0.01,
                      acc_noise=0.01)


def test_options_reach_the_estimator():
    sim = fieldcal.simulate(samples=600, seed=4)
    two_step = fieldcal.calibrate(sim["mag"], sim["acc"], method="two_step")
    assert two_step.method == "two_step" and two_step.covariance is None
    assert two_step.names == []
    sphere = fieldcal.calibrate(sim["mag"], sim["acc"], mag_model="sphere",
                                acc_model="diagonal", mag_noise=0.01,
                                acc_noise=0.01)
    assert (sphere.mag_model, sphere.acc_model) == ("sphere", "diagonal")
    assert sphere.gauge == "mag_frame"
    assert json.loads(sphere.to_json())["noise"] == {
        "mag": 0.01, "acc": 0.01, "estimated": False}
    ml = fieldcal.calibrate(sim["mag"], sim["acc"], method="ml",
                            gauge="acc_upper", loss="cauchy")
    assert ml.method == "ml" and ml.gauge == "acc_upper"
    assert json.loads(ml.to_json())["loss"]["type"] == "cauchy"
    assert np.allclose(np.tril(ml.acc.K, -1), 0)


@needs_tool
def test_calibrations_in_place_of_the_tools_files(tmp_path):
    """prior, mag_calibration and acc_calibration take a Calibration where
    the tool takes a file, and give the tool's result."""
    sim_csv, prior_json = tmp_path / "sim.csv", tmp_path / "prior.json"
    run_tool("simulate", "--samples", "400", "--seed", "6", "--output",
             str(sim_csv))
    sim = fieldcal.simulate(samples=400, seed=6)
    earlier = fieldcal.simulate(samples=400, seed=7)
    prior = fieldcal.calibrate(earlier["mag"], earlier["acc"])
    prior_json.write_text(prior.to_json())
    for tool_flags, options in (
            (["--prior", str(prior_json)], {"prior": prior}),
            (["--acc_model", "fixed", "--acc_calibration", str(prior_json)],
             {"acc_model": "fixed", "acc_calibration": prior}),
            (["--mag_model", "bias", "--mag_calibration", str(prior_json)],
             {"mag_model": "bias", "mag_calibration": prior})):
        out = tmp_path / "tool.json"
        run_tool("calibrate", "--input", str(sim_csv), *tool_flags,
                 "--output", str(out))
        cal = fieldcal.calibrate(sim["mag"], sim["acc"], **options)
        assert cal.to_json() == out.read_text(), tool_flags
    # The held sensor is the given one; a prior of the same device narrows
    # every sigma.
    np.testing.assert_array_equal(cal.mag.K, prior.mag.K)
    fixed = fieldcal.calibrate(sim["mag"], sim["acc"], acc_model="fixed",
                               acc_calibration=prior)
    np.testing.assert_array_equal(fixed.acc.K, prior.acc.K)
    np.testing.assert_array_equal(fixed.acc.b, prior.acc.b)
    alone = fieldcal.calibrate(sim["mag"], sim["acc"])
    with_prior = fieldcal.calibrate(sim["mag"], sim["acc"], prior=prior)
    assert np.all(np.diag(with_prior.covariance) < np.diag(alone.covariance))


def test_calibration_options_are_refused_as_the_tool_refuses_them():
    sim = fieldcal.simulate(samples=300, seed=1)
    cal = fieldcal.calibrate(sim["mag"], sim["acc"])
    with pytest.raises(ValueError, match="--mag_calibration needs a restricted --mag_model"):
        fieldcal.calibrate(sim["mag"], sim["acc"], mag_calibration=cal)
    with pytest.raises(ValueError, match="--method ml does not take a --prior"):
        fieldcal.calibrate(sim["mag"], sim["acc"], method="ml", prior=cal)
    with pytest.raises(ValueError, match="the prior is in gauge mag_upper"):
        fieldcal.calibrate(sim["mag"], sim["acc"], gauge="acc_upper", prior=cal)
    two_step = fieldcal.calibrate(sim["mag"], sim["acc"], method="two_step")
    with pytest.raises(ValueError, match="a prior needs 'uncertainty'"):
        fieldcal.calibrate(sim["mag"], sim["acc"], prior=two_step)
    with pytest.raises(TypeError, match="prior must be a fieldcal.Calibration, got str"):
        fieldcal.calibrate(sim["mag"], sim["acc"], prior="prior.json")


def test_handheld_simulation_matches_the_tool(tmp_path):
    mag_csv, acc_csv = tmp_path / "mag.csv", tmp_path / "acc.csv"
    run_tool("simulate", "--trajectory", "handheld", "--samples", "500",
             "--seed", "4", "--output", str(mag_csv), "--acc_output",
             str(acc_csv))
    sim = fieldcal.simulate(trajectory="handheld", samples=500, seed=4)
    table = np.genfromtxt(mag_csv, delimiter=",", names=True)
    np.testing.assert_array_equal(table["t"], sim["times"])
    np.testing.assert_array_equal(table["still"] == 1, sim["still"])
    inertial = np.genfromtxt(acc_csv, delimiter=",", names=True)
    np.testing.assert_array_equal(
        np.column_stack([inertial[c] for c in ("gx", "gy", "gz")]), sim["gyro"])
    # The pairs' accelerometer readings are every fourth inertial one.
    np.testing.assert_array_equal(sim["inertial_acc"][::4], sim["acc"])
    assert sim["inertial_times"][4] == sim["times"][1]
    with pytest.raises(ValueError, match="trajectory"):
        fieldcal.simulate(trajectory="spiral")


def test_simulated_scale_errors_are_the_truths():
    plain = fieldcal.simulate(samples=50, seed=3)
    scaled = fieldcal.simulate(samples=50, seed=3, acc_scale_error=[0.2, -0.2, 0.1])
    # Raw axis i reads (1 + e_i) times what it did: rows of K^-1 scale.
    np.testing.assert_allclose(
        np.linalg.inv(scaled["truth"].acc.K),
        np.diag([1.2, 0.8, 1.1]) @ np.linalg.inv(plain["truth"].acc.K),
        rtol=1e-12)
    with pytest.raises(TypeError, match="acc_scale_error must be three numbers"):
        fieldcal.simulate(acc_scale_error=0.2)


SHOTS = os.path.join(SOURCE_DIR, "data", "sap6", "shots.csv")
SURVEY_READ = dict(mag_columns="mag_x,mag_y,mag_z",
                   acc_columns="grav_x,grav_y,grav_z", group_column="group",
                   where="device=HC")


@needs_tool
def test_survey_shots_as_the_tool_calibrates_them(tmp_path):
    shots = fieldcal.load_recording(SHOTS, **SURVEY_READ)
    assert len(shots["groups"]) == 24
    assert shots["groups"][0] is None  # 'free'
    assert shots["groups"][8] == "same_direction_A"
    cal = fieldcal.calibrate(**shots, pointing_axis="-x",
                             acc_reads_gravity=True)
    path = tmp_path / "hc.json"
    run_tool("calibrate", "--input", SHOTS, "--where", "device=HC",
             "--group_column", "group", "--pointing_axis", "-x",
             "--acc_reads_gravity", "--mag_columns", "mag_x,mag_y,mag_z",
             "--acc_columns", "grav_x,grav_y,grav_z", "--output", str(path))
    assert cal.to_json() == path.read_text()
    survey = json.loads(cal.to_json())["survey"]
    assert [g["name"] for g in survey["groups"]] == [
        "same_direction_A", "same_direction_B"]
    assert 0 < survey["spread_deg"] < survey["held_out_spread_deg"]


def test_survey_groups_are_checked():
    shots = fieldcal.load_recording(SHOTS, **SURVEY_READ)
    with pytest.raises(ValueError, match="need the pointing axis"):
        fieldcal.calibrate(**shots)
    with pytest.raises(ValueError, match="unknown pointing_axis 'w'"):
        fieldcal.calibrate(**shots, pointing_axis="w")
    with pytest.raises(ValueError, match="23 groups for 24"):
        fieldcal.calibrate(shots["mag"], shots["acc"],
                           groups=shots["groups"][:23], pointing_axis="-x")
    with pytest.raises(TypeError, match="groups must hold strings or None"):
        fieldcal.calibrate(shots["mag"], shots["acc"], groups=[1] * 24,
                           pointing_axis="-x")
    with pytest.raises(ValueError, match="no row matches --where"):
        fieldcal.load_recording(SHOTS, **dict(SURVEY_READ, where="device=XX"))
