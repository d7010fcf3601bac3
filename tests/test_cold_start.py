"""What a fast cold start rests on: every compiled kernel can be cached (none bakes a runtime
address into its code), and the Dryden discretisation's on-disk memo gives scipy's numbers bit
for bit. (Timings: ``scripts/cold_start.py``.)"""

import importlib
import pkgutil

import numba
import numpy as np
from numba.core.dispatcher import Dispatcher

import delfly_gym.envs
import delfly_gym.plant
from delfly_gym.plant import dynamics, turbulence
from delfly_gym.plant.simulator import PlantConfig, TunnelSimulator


def _dispatchers():
    for pkg in (delfly_gym.plant, delfly_gym.envs):
        for info in pkgutil.iter_modules(pkg.__path__):
            module = importlib.import_module(f"{pkg.__name__}.{info.name}")
            for name, obj in vars(module).items():
                if isinstance(obj, Dispatcher) and obj.py_func.__module__ == module.__name__:
                    yield f"{module.__name__}.{name}", obj


def test_every_kernel_is_declared_cacheable():
    # numba's NullCache is the cache of a dispatcher declared without cache=True
    uncached = [name for name, d in _dispatchers() if type(d._cache).__name__ == "NullCache"]
    assert not uncached


def test_the_control_period_can_be_cached():
    """The fused control period calls mj_step through an address passed at run time: its
    compiled code holds no dynamic address (numba refuses to cache code that does)."""
    sim = TunnelSimulator(PlantConfig(wind_speed_mps=1.2))
    sim.reset_vehicle(0, np.random.default_rng(0))
    sim.step()
    assert dynamics.HAVE_COMPILED_STEP
    overloads = list(dynamics._control_period_compiled.overloads.values())
    assert overloads
    for cres in overloads:
        assert not cres.library.has_dynamic_globals
        assert dynamics._control_period_compiled._cache._impl.check_cachable(cres)


def test_the_dryden_memo_is_exact(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    tau, dt = 0.5 / 1.2, 1.0 / 120.0
    expected = turbulence._van_loan(tau, dt)
    first = turbulence._second_order_discretisation(tau, dt)  # computed, then written
    assert len(list(tmp_path.glob("turbulence.dryden-*.json"))) == 1
    second = turbulence._second_order_discretisation(tau, dt)  # read back
    for a, b, c in zip(expected, first, second, strict=True):
        assert a.tobytes() == b.tobytes() == c.tobytes()
    for path in tmp_path.glob("turbulence.dryden-*.json"):
        path.write_text("{not json")  # a damaged memo is recomputed
    third = turbulence._second_order_discretisation(tau, dt)
    for a, c in zip(expected, third, strict=True):
        assert a.tobytes() == c.tobytes()


def test_an_unwritable_memo_directory_falls_back(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(blocker / "below"))  # cannot be created
    tau, dt = 0.5 / 2.0, 1.0 / 120.0
    for a, b in zip(turbulence._van_loan(tau, dt), turbulence._second_order_discretisation(tau, dt), strict=True):
        assert a.tobytes() == b.tobytes()
