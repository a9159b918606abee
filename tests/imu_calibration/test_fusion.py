"""Fusion with VQF: frame convention, BROAD RMSE against plain vqf, flags and bad input."""

import numpy as np
import pytest

from ergocap.fusion import broad_errors, fuse, read_broad
from ergocap.io.recording import InputError, Recording
from ergocap.rotations import rotate

TRIALS = ["02_undisturbed_slow_rotation_B", "07_undisturbed_fast_rotation_B", "30_disturbed_stationary_magnet_C",
          "33_disturbed_attached_magnet_2cm"]


def _static_rec(n=400, acc=(0.0, 9.81, 0.0), unit="m/s^2"):
    return Recording(np.arange(n) / 100.0, ("s",), np.full((n, 1, 4), np.nan), 100.0,
                     acc=np.tile(acc, (n, 1, 1)).astype(float), gyr=np.zeros((n, 1, 3)),
                     mag=np.tile([0.0, 0, 45.0], (n, 1, 1)), source={"acc_unit": unit, "gyr_unit": "rad/s", "mag_unit": "uT"})


def test_convention_q_ECS_TRF_on_its_side():
    # docs/conventions.md worked check: y up at rest -> rotate(q, acc) points up (z).
    res = fuse(_static_rec(), mode="6d")
    q = res.recording.quat[-1, 0]
    up = rotate(q, np.array([0.0, 9.81, 0.0]))
    assert np.allclose(up, [0, 0, 9.81], atol=1e-3)
    assert res.recording.source["ecs"] == "VQF6D"


def test_units_and_gravity_checks():
    with pytest.raises(InputError, match="'acc' is in 'LSB'"):
        fuse(_static_rec(unit="LSB"), mode="6d")
    with pytest.raises(InputError, match="not gravity"):
        fuse(_static_rec(acc=(0.0, 1.0, 0.0)), mode="6d")  # data in g


def test_nan_samples_are_gaps_and_flagged():
    rec = _static_rec()
    rec.gyr[50:55, 0, 1] = np.nan
    rec.acc[100, 0, 0] = np.nan
    res = fuse(rec, mode="9d")
    assert np.isnan(res.recording.quat[50:55, 0]).all()
    assert np.isfinite(res.recording.quat[56:, 0]).all()
    assert res.invalid[50:55, 0].all() and res.invalid[100, 0] and res.invalid.sum() == 6


def test_saturation_is_flagged():
    rec = _static_rec()
    rec.acc[:] += np.random.default_rng(0).normal(0, 0.01, rec.acc.shape)
    rec.acc[300:310, 0, 1] = 19.6  # a 2 g accelerometer at its limit
    rec.gyr[200:220, 0, 2] = 0.5  # held at the limit
    rec.gyr[180:200, 0, 2] = np.linspace(0, 0.45, 20)
    res = fuse(rec, mode="6d")
    assert res.saturated[200:220, 0].all() and res.saturated[300:310, 0].all()
    assert not res.saturated[:180, 0].any() and res.saturated.sum() == 30
    res = fuse(rec, mode="6d", full_scale={"gyr": 0.5})
    assert res.saturated[200:220, 0].all() and not res.saturated[199, 0]


@pytest.mark.parametrize("trial", TRIALS)
def test_broad_not_worse_than_plain_vqf(shared_data, trial):
    from vqf import VQF, offlineVQF

    path = shared_data / "broad" / f"{trial}.hdf5"
    rec = read_broad(path)
    qo, mov = rec.source["opt_quat"], rec.source["movement"]
    g, a, m = (np.ascontiguousarray(x[:, 0]) for x in (rec.gyr, rec.acc, rec.mag))
    plain = {("9d", False): VQF(1 / rec.rate_hz).updateBatch(g, a, m)["quat9D"],
             ("9d", True): offlineVQF(g, a, m, 1 / rec.rate_hz, None)["quat9D"],
             ("6d", False): VQF(1 / rec.rate_hz).updateBatch(g, a)["quat6D"]}
    for (mode, off), qp in plain.items():
        res = fuse(rec, mode=mode, offline=off)
        align = mode == "6d"
        ours = broad_errors(res.recording.quat[:, 0], qo, mov, align_heading=align)
        ref = broad_errors(qp, qo, mov, align_heading=align)
        assert ours.total_deg <= ref.total_deg + 0.1, (mode, off, ours, ref)
    published = {"02": 1.38, "07": 1.75, "30": 2.57, "33": 3.75}[trial[:2]]
    assert broad_errors(fuse(rec).recording.quat[:, 0], qo, mov).total_deg == pytest.approx(published, abs=0.02)
