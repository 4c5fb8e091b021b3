"""The disturbance source's compiled outputs (fmu_sources.compiled.disturbance) against its reference.

The reference is ``ReadableDisturbanceSource(...)``: the terms' own ``add`` on Python floats.
Random parameter sets (each term on or off, zero gains, a random CSV force table) are evaluated at
random times that hit every switching instant exactly, go backwards (a rollback before the hand
grabs) and run past the table's ends, with steps, get_state / set_state and reset in between; F and
M must agree to 1e-12 (the kernel does the reference's operations in its order).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmu_sources.cores.disturbance import DisturbanceSource, ReadableDisturbanceSource

RTOL = 1e-12


def random_params(rng: np.random.Generator, folder: Path, case: int) -> dict:
    """Each term on with probability 1/2 (else its zero); every fifth case all gains zero."""
    on = rng.random(7) < 0.5
    if case % 5 == 0:
        on[:] = False
    params: dict = {}
    if on[0]:
        params |= {
            "sine_F0": rng.normal(0, 5, 3),
            "sine_A": rng.normal(0, 5, 3) * (case % 3 != 0),
            "sine_omega": rng.uniform(0, 10),
        }
        params["sine_phi"] = rng.uniform(-3, 3)
    if on[1]:
        params |= {
            "pulse_F": rng.normal(0, 30, 3),
            "pulse_on": rng.uniform(0, 2),
            "pulse_duration": rng.uniform(0.1, 1),
        }
    if on[2]:
        params |= {"weight_mass": rng.uniform(0, 2), "weight_on": rng.uniform(0, 2), "weight_g": rng.uniform(9, 10)}
    if on[3]:
        hand_on = rng.uniform(0, 2)
        params |= {"hand_stiffness": rng.uniform(0, 1e3), "hand_damping": rng.uniform(0, 50), "hand_on": hand_on}
        params["hand_off"] = hand_on + rng.uniform(0.1, 2)
    if on[4]:
        params |= {"wall_stiffness": rng.uniform(1, 1e4), "wall_damping": rng.uniform(0, 100)}
        params |= {"wall_point": rng.normal(0, 0.2, 3), "wall_normal": rng.normal(0, 1, 3)}
    if on[5]:
        rows = int(rng.integers(1, 12))
        times = np.cumsum(rng.uniform(0.05, 0.5, rows)) - 0.3
        forces = rng.normal(0, 10, (rows, 3))
        path = folder / f"table{case}.csv"
        path.write_text(
            "t,Fx,Fy,Fz\n"
            + "".join(",".join(map(repr, row)) + "\n" for row in np.column_stack([times, forces]).tolist())
        )
        params["table_file"] = str(path)
    if on[6]:
        m_on = rng.uniform(0, 2)
        params |= {"moment_M0": rng.normal(0, 2, 3), "moment_on": m_on, "moment_off": m_on + rng.uniform(0.1, 2)}
    return params


def switching_times(params: dict) -> list[float]:
    """Every instant where a term switches (hit exactly), and the table's rows."""
    times = [params.get(k, 0.0) for k in ("pulse_on", "weight_on", "hand_on", "hand_off", "moment_on", "moment_off")]
    if "pulse_on" in params:
        times.append(params["pulse_on"] + params["pulse_duration"])
    if "table_file" in params:
        times += [float(line.split(",")[0]) for line in Path(params["table_file"]).read_text().splitlines()[1:]]
    return times


@pytest.mark.parametrize("case", range(40))
def test_compiled_outputs_equal_the_reference(tmp_path, case):
    rng = np.random.default_rng(100 + case)
    params = random_params(rng, tmp_path, case)
    fast, reference = DisturbanceSource(params), ReadableDisturbanceSource(params)
    assert type(reference) is ReadableDisturbanceSource and isinstance(fast, ReadableDisturbanceSource)
    times = np.concatenate([np.sort(rng.uniform(-0.5, 4.5, 40)), switching_times(params), rng.uniform(-0.5, 4.5, 10)])
    saved = None
    for i, t in enumerate(times.tolist()):
        u = np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)])
        for size in (6, 3):
            y_fast, y_reference = np.full(size, np.nan), np.full(size, np.nan)
            fast.outputs(t, u, y_fast)
            reference.outputs(t, u, y_reference)
            np.testing.assert_allclose(y_fast, y_reference, rtol=RTOL, atol=RTOL, err_msg=f"t = {t}, {params}")
        fast.step(t, 1e-3, u)
        reference.step(t, 1e-3, u)
        assert fast.get_state() == reference.get_state()
        if i == 20:
            saved = fast.get_state()
        elif i == 45 and saved is not None:
            fast.set_state(saved)
            reference.set_state(saved)
        elif i == 55:
            fast.reset()
            reference.reset()
    np.testing.assert_allclose(fast.moment_at(1.0), reference.moment_at(1.0), rtol=RTOL, atol=RTOL)
    np.testing.assert_allclose(fast.force(1.0, [0.1, 0.2, 0.3]), reference.force(1.0, [0.1, 0.2, 0.3]), rtol=RTOL)


def test_the_hand_latches_in_step_and_outputs_alike():
    """The compiled step latches at the first t >= hand_on and releases before it, as outputs() does."""
    params = {"hand_stiffness": 100.0, "hand_damping": 2.0, "hand_on": 1.0, "hand_off": 3.0}
    fast, reference = DisturbanceSource(params), ReadableDisturbanceSource(params)
    for t, p in ((0.5, 0.1), (1.0, 0.2), (1.5, 0.3), (0.9, 0.4), (1.2, 0.5)):
        u = np.array([p, -p, 2 * p, 0.0, 0.0, 0.0])
        fast.step(t, 1e-3, u)
        reference.step(t, 1e-3, u)
        assert fast.get_state() == reference.get_state()
    assert fast.get_state() == [1.0, 0.5, -0.5, 1.0]


def test_bad_input_sizes_are_refused():
    src = DisturbanceSource({"sine_A": [0.0, 0.0, 1.0], "sine_omega": 1.0})
    with pytest.raises(ValueError, match="disturbance input u must have 6 entries .*, got 5"):
        src.outputs(0.0, np.zeros(5), np.zeros(6))
    with pytest.raises(ValueError, match="disturbance output y must have 3 .* entries, got 2"):
        src.outputs(0.0, np.zeros(6), np.zeros(2))
    y = np.zeros(6)
    src.outputs(0.0, [0.0] * 6, y)  # a list is taken as an array
    np.testing.assert_array_equal(y, 0.0)


def test_the_wall_never_pulls_in_both():
    """Barely in the wall, moving out or in: K d - D v.n of either sign (the wall adds only a push)."""
    params = {"wall_stiffness": 1e3, "wall_damping": 100.0, "wall_normal": [0.0, 0.0, 1.0]}
    fast, reference = DisturbanceSource(params), ReadableDisturbanceSource(params)
    pulled = pushed = 0
    for vz in np.linspace(-0.05, 0.05, 41).tolist():
        u = np.array([0.0, 0.0, -0.001, 0.0, 0.0, vz])
        y_fast, y_reference = np.zeros(6), np.zeros(6)
        fast.outputs(0.0, u, y_fast)
        reference.outputs(0.0, u, y_reference)
        np.testing.assert_allclose(y_fast, y_reference, rtol=RTOL, atol=RTOL)
        pulled += y_reference[2] == 0.0
        pushed += y_reference[2] > 0.0
    assert pulled > 5 and pushed > 5
