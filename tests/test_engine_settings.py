"""What quadadapt changes in how MuJoCo steps, and that it changes no number: the engine's
profiler is off while a flight or a floor steps (and as it was afterwards), and the vehicle's
collision pass is off (no geom of it can collide)."""

from __future__ import annotations

import contextlib
import threading

import mujoco
import numpy as np
import pytest

from quadadapt.campaign import bench
from quadadapt import load_scenario
from quadadapt.plant import engine
from quadadapt.sim.batch import BatchFlight
from quadadapt.sim.flight import Flight


def _short(name: str, seconds: float = 0.2):
    return bench._with_duration(load_scenario(name), seconds)[0]


@pytest.fixture
def timer_on():
    """The engine's profiler installed (as the bindings leave it after ``import mujoco``) for
    the test, and the slot as it was afterwards. Where the bindings install none, a C
    function of the right type (``double f(void)``) stands in for theirs."""
    slot = engine._timer_slot()
    if slot is None:
        pytest.skip("this MuJoCo build does not export mjcb_time")
    before = slot.value
    if before is None:
        slot.value = engine.ctypes.cast(engine.ctypes.CDLL(None).drand48, engine.ctypes.c_void_p).value
    try:
        yield slot.value
    finally:
        slot.value = before


def test_the_bindings_install_a_profiler_that_their_getter_does_not_show():
    """Why plant/engine.py exists: after ``import mujoco`` MuJoCo's mjcb_time is set (the
    profiler accumulates in MjData.timer) while ``get_mjcb_time()`` answers None. If a later
    mujoco stops doing this, this test says so and the profiler switch is a no-op."""
    if not engine.profiler_installed():
        pytest.skip("this mujoco does not install a profiler at import")
    assert mujoco.get_mjcb_time() is None
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=10)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].number == 10
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0
    with engine.profiler_off():
        data2 = mujoco.MjData(model)
        mujoco.mj_step(model, data2, nstep=10)
        assert data2.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0


@pytest.mark.parametrize("path", ["python", "compiled"])
def test_a_flight_steps_with_the_profiler_off_and_puts_it_back(timer_on, path):
    seen = []
    flight = Flight(_short("identify"), path=path)
    flight.run(progress=lambda t: seen.append(engine.profiler_installed()))
    assert seen and not any(seen)
    assert engine._timer_slot().value == timer_on


def test_a_batch_steps_with_the_profiler_off_and_puts_it_back(timer_on):
    seen = []
    sc = _short("identify")
    BatchFlight([sc, sc]).run(progress=lambda k: seen.append(engine.profiler_installed()))
    assert seen and not any(seen)
    assert engine._timer_slot().value == timer_on


def test_the_profiler_comes_back_after_an_error(timer_on):
    with pytest.raises(RuntimeError), engine.profiler_off():
        assert not engine.profiler_installed()
        raise RuntimeError("boom")
    assert engine._timer_slot().value == timer_on


def test_a_timer_the_user_installed_stays_on(timer_on):
    calls = []

    def clock() -> float:
        calls.append(1)
        return 0.0

    mujoco.set_mjcb_time(clock)
    try:
        Flight(_short("identify", 0.01), path="compiled").run()
    finally:
        mujoco.set_mjcb_time(None)
        engine._timer_slot().value = timer_on
    assert len(calls) > 0


def test_flights_in_threads_share_one_switch(timer_on):
    """Overlapping uses from threads: off while any is inside, back as it was after the last."""
    inside, release = threading.Barrier(3), threading.Event()

    def worker():
        with engine.profiler_off():
            inside.wait()
            release.wait()

    threads = [threading.Thread(target=worker) for _ in range(2)]
    for t in threads:
        t.start()
    inside.wait()
    assert not engine.profiler_installed()
    release.set()
    for t in threads:
        t.join()
    assert engine._timer_slot().value == timer_on


def test_the_profiler_changes_no_number(timer_on, monkeypatch):
    sc = _short("identify-realistic", 0.3)
    off = Flight(sc, path="compiled").run()
    import quadadapt.sim.flight as flight_module

    monkeypatch.setattr(flight_module, "profiler_off", contextlib.nullcontext)
    seen = []
    on = Flight(sc, path="compiled").run(progress=lambda t: seen.append(engine.profiler_installed()))
    assert seen and all(seen)
    for k in off.log:
        np.testing.assert_array_equal(off.log[k], on.log[k], err_msg=k)


def test_the_vehicle_has_no_collision_pass_and_the_same_physics():
    """No geom of the vehicle can collide (contype = conaffinity = 0), so the collision pass is
    off in the compiled model; with it on, the same flight gives the same log bit for bit."""
    sc = _short("identify", 0.5)
    flight = Flight(sc, path="compiled")
    model = flight.model
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
               for g in range(model.ngeom) if model.geom_bodyid[g] != 0)
    off = flight.run()
    again = Flight(sc, path="compiled")
    again.model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    on = again.run()
    assert not (again.model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT)
    for k in off.log:
        np.testing.assert_array_equal(off.log[k], on.log[k], err_msg=k)


def test_the_bench_floors_step_as_the_flights_do_and_the_stock_one_with_the_profiler(timer_on, monkeypatch, tmp_path):
    sc = _short("identify", 0.05)
    result = Flight(sc, path="compiled").run()
    model, _ = bench.floor_model(result, tmp_path / "run")
    states = []
    real = bench.mujoco.mj_step

    def recording(m, d, nstep=1):
        states.append(engine.profiler_installed())
        real(m, d, nstep=nstep)

    monkeypatch.setattr(bench.mujoco, "mj_step", recording)
    bench.engine_floor(model, 10)
    bench.engine_floor_flying(model, result)
    assert states and not any(states)
    states.clear()
    bench.engine_floor(model, 10, stock=True)
    assert states == [True]
