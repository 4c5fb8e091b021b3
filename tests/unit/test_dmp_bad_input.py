"""Bad input to the DMP library: a ValueError that names the argument and its value."""

import numpy as np
import pytest

from fmu_sources import dmp
from tests.conftest import GOAL, P0


def test_demonstration_with_fewer_than_two_samples():
    with pytest.raises(ValueError, match="at least 2 samples, got 1"):
        dmp.from_arrays([0.0], [[0.0, 0.0, 0.0]])


def test_demonstration_time_not_increasing():
    with pytest.raises(ValueError, match=r"strictly increasing; t\[1\] = 1.0, t\[2\] = 1.0"):
        dmp.from_arrays([0.0, 1.0, 1.0], np.zeros((3, 3)))


def test_demonstration_with_nan():
    y = np.zeros((3, 3))
    y[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"demonstration y has a non-finite value at index \[1, 2\]"):
        dmp.from_arrays([0.0, 1.0, 2.0], y)


def test_demonstration_wrong_number_of_columns():
    with pytest.raises(ValueError, match=r"3 columns, got shape \(3, 2\)"):
        dmp.from_arrays([0.0, 1.0, 2.0], np.zeros((3, 2)))


def test_csv_missing_and_malformed(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        dmp.from_csv(tmp_path / "nope.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z\n0,0,0\n1,1,1\n")
    with pytest.raises(ValueError, match="must have 4 columns"):
        dmp.from_csv(bad)
    bad.write_text("t,x,y,z\n0,0,0,zero\n")
    with pytest.raises(ValueError, match="not a numeric CSV"):
        dmp.from_csv(bad)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"tau": 0.0}, "tau must be a finite number > 0, got 0.0"),
        ({"tau": -1.0}, "tau must be a finite number > 0, got -1.0"),
        ({"n_kernels": 1}, "n_kernels must be an integer >= 2, got 1"),
        ({"k": -1600.0}, "k must be a finite number > 0, got -1600.0"),
        ({"d": -80.0}, "d must be a finite number > 0, got -80.0"),
        ({"alpha_s": -4.0}, "alpha_s must be a finite number > 0, got -4.0"),
        ({"formulation": "ijspeert"}, "formulation must be one of bio, classic; got 'ijspeert'"),
        ({"regression": "magic"}, "regression must be one of least_squares, lwr; got 'magic'"),
    ],
)
def test_bad_learning_arguments(demo, kwargs, message):
    with pytest.raises(ValueError, match=message):
        dmp.learn(demo, **kwargs)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"a_sig": -300.0}, "a_sig must be a finite number >= 0, got -300.0"),
        ({"c_sig": 0.0}, "c_sig must be a finite number > 0, got 0.0"),
    ],
)
def test_bad_phase_stop_arguments(bio_model, kwargs, message):
    with pytest.raises(ValueError, match=message):
        dmp.CoupledDmp(bio_model, **kwargs)


def test_bad_scaling(bio_model):
    with pytest.raises(ValueError, match="tau must be a finite number > 0, got -2.0"):
        bio_model.with_tau(-2.0)
    with pytest.raises(ValueError, match="goal must be finite"):
        bio_model.with_goal([np.inf, 0.0, 0.0])


def test_storage_round_trip_and_bad_files(tmp_path, bio_model):
    path = tmp_path / "dmp.json"
    dmp.save(bio_model, path)
    back = dmp.load(path)
    assert back.formulation == bio_model.formulation and back.tau == bio_model.tau
    assert np.array_equal(back.weights, bio_model.weights)
    assert np.array_equal(back.centers, bio_model.centers)
    text = path.read_text()
    assert '"format": "dmp-cosim/dmp"' in text and '"version": 1' in text
    path.write_text(text.replace('"version": 1', '"version": 99'))
    with pytest.raises(ValueError, match="unsupported DMP document version 99"):
        dmp.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="is not JSON"):
        dmp.load(path)
    with pytest.raises(ValueError, match="does not exist"):
        dmp.load(tmp_path / "missing.json")


def test_failed_save_leaves_no_half_file(tmp_path, bio_model, monkeypatch):
    path = tmp_path / "dmp.json"
    dmp.save(bio_model, path)
    before = path.read_text()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr("fmu_sources.dmp.storage.os.replace", boom)
    with pytest.raises(OSError):
        dmp.save(bio_model.with_goal(P0), path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["dmp.json"]


def test_minimum_jerk_bad_arguments():
    with pytest.raises(ValueError, match="duration must be a finite number > 0, got 0.0"):
        dmp.minimum_jerk(P0, GOAL, duration=0.0)
