"""A sweep of bad input over the whole public API: every argument of every entry point, every kind of bad value.

Each public callable (``ftqp.__all__``, ``ftqp.qp``, ``ftqp.controllers``,
``ftqp.simulation``, ``ftqp.atlas``, ``ftqp.models`` and the functions the docs
name, such as ``ftqp.qp.kkt.certify``) has one valid call in :data:`CALLS`.
Every argument of that call is replaced in turn by each bad value of its kind
(:data:`BAD`: arrays, joint indices, counts, numbers, names, objects), and the
call must either raise an :class:`ftqp.errors.FtqpError` with a one-line
message, or, for a value that can mean something (a scalar broadcast, an empty
set of faults, a transposed square matrix), answer normally. A value that means
nothing (NaN, a string for a number, a bool for an index, complex numbers,
ragged sequences) must raise, unless :data:`MEANINGFUL` says why it is valid
there. :func:`test_every_public_callable_is_swept` keeps the table complete: a
new public function without a valid call here fails it.
"""

from __future__ import annotations

import atexit
import importlib
import inspect
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ftqp
import ftqp.atlas
import ftqp.controllers
import ftqp.limits
import ftqp.models
import ftqp.qp
import ftqp.simulation
from ftqp import errors
from ftqp.arms import joint_box
from ftqp.qp import kkt

RNG = np.random.default_rng(20261215)
J = RNG.standard_normal((3, 5))
QD = RNG.standard_normal(5)
LIM = ftqp.Limits(qd_max=1.0, dqd_max=0.3)
MASK = np.zeros((4, 5), dtype=bool)
MASK[:, 1] = True
PANDA = ftqp.models.panda()
Q7 = np.deg2rad([10, -40, 20, -120, 15, 95, 30])


def _nan_first(x):
    a = np.array(x, dtype=float)
    a.flat[0] = np.nan  # not ravel(): a copy for a Fortran-ordered array
    return a


# name -> (make the bad value from the valid one, must it raise?)
ARRAYS = {
    "NaN": (_nan_first, True),
    "-inf": (lambda x: np.full(np.shape(x), -np.inf), False),  # no lower bound, where a bound is asked
    "empty": (lambda x: np.zeros(0), False),
    "empty 2-D": (lambda x: np.zeros((0, 0)), False),
    "scalar": (lambda x: 1.0, False),
    "3-D": (lambda x: np.zeros((2, 2, 2)), True),
    "complex": (lambda x: np.asarray(x, float) + 1j, True),
    "strings": (lambda x: np.full(np.shape(x), "a", dtype=object), True),
    "a string": (lambda x: "abc", True),
    "a dict": (lambda x: {"a": 1}, True),
    "ragged": (lambda x: [[1.0, 2.0], [3.0]], True),
    "one entry short": (lambda x: np.asarray(x, float)[..., :-1], False),
    "transposed": (lambda x: np.asarray(x, float).T, False),
    "bools": (lambda x: np.ones(np.shape(x), dtype=bool), False),
}
INDICES = {
    "out of range": ([99], True), "negative": ([-1], True), "repeated": ([1, 1], True), "a float": ([1.5], True),
    "NaN": ([np.nan], True), "a bool": ([True], True), "a string": ("1", True), "nested": ([[1]], True),
    "beyond int64": ([2**70], True), "complex": ([1j], True), "a dict": ({"a": 1}, True),
}
COUNTS = {
    "-1": (-1, True), "0": (0, False), "a bool": (True, True), "a float": (2.5, True), "a string": ("3", True),
    "NaN": (np.nan, True), "inf": (np.inf, True), "complex": (1j, True),
}
NUMBERS = {
    "NaN": (np.nan, True), "inf": (np.inf, False), "-1": (-1.0, False), "0": (0.0, False), "a string": ("a", True),
    "complex": (1j, True), "a bool": (True, False), "a list": ([1.0, 2.0], True),
}
NAMES = {"unknown": ("no-such-name", True), "empty": ("", True), "a number": (3, True), "a list": (["a"], True)}
PATHS = {"empty": ("", True), "a number": (3, True), "a list": (["a"], True),
         "inside a file": (lambda _: str(FOLDER / "problem.npz" / "x"), True),
         "missing folder": (lambda _: str(FOLDER / "no" / "such" / "folder" / "x"), False)}
OBJECTS = {"a string": ("no-such-thing", True), "a number": (3, True), "a dict": ({"a": 1}, True)}
BAD = {"array": ARRAYS, "indices": INDICES, "count": COUNTS, "number": NUMBERS, "name": NAMES, "object": OBJECTS,
       "path": PATHS}


@dataclass
class Call:
    """A valid call: ``f(**kwargs)``; ``kinds`` says which bad values each argument gets (default: by its value).

    ``target`` is the public callable the call sweeps when ``f`` wraps it; ``out`` names an argument that is an
    output path: each call gets a fresh one, and a call that raises must leave nothing there.
    """

    f: Any
    kwargs: dict
    kinds: dict = field(default_factory=dict)
    target: Any = None
    out: str | None = None

    def kind(self, arg: str) -> str | None:
        if arg in self.kinds:
            return self.kinds[arg]
        value = self.kwargs[arg]
        if isinstance(value, bool) or value is None:
            return None  # flags and optional arguments left at their default
        if isinstance(value, (int, np.integer)):
            return "count"
        if isinstance(value, (float, np.floating)):
            return "number"
        if isinstance(value, str):
            return "name"
        if isinstance(value, (np.ndarray, list)) and np.asarray(value).dtype.kind in "fiub":
            return "array"
        return "object"


def _calls() -> dict[str, Call]:
    from ftqp import atlas, controllers, simulation

    line = simulation.CartesianLine(PANDA.position(Q7), PANDA.position(Q7) + np.array([0.01, 0, 0]), 0.05)
    quintic = simulation.JointQuintic(PANDA, Q7, Q7 + 0.1, 0.05)
    planar = ftqp.models.paper_planar5()
    prob = ftqp.build(J, QD, [1], LIM)
    saved = prob.save(FOLDER / "problem.npz")
    scenario = simulation.get_scenario("panda-limits")
    run = simulation.simulate(PANDA, quintic, Q7, [simulation.Lock(1, 0.01)], dt=0.01, progress=False)
    store = atlas.run_atlas(planar, FOLDER / "atlas.zarr", 16, rows="xy", chunk_size=8, progress=False).path
    task = atlas.Task(rows="xy").checked(planar)
    fault = {"J": J, "qd": QD, "locked": [1]}
    idx = {"locked": "indices"}
    return {
        "ftqp.closed_form": Call(ftqp.closed_form, {**fault, "strategy": "compensate", "method": "pinv"}, idx),
        "ftqp.closed_form_batch": Call(ftqp.closed_form_batch, {"J": np.stack([J] * 4), "qd": np.stack([QD] * 4),
                                                                "locked_mask": MASK}),
        "ftqp.restart": Call(ftqp.restart, dict(fault), idx),
        "ftqp.lost_contribution": Call(ftqp.lost_contribution, dict(fault), idx),
        "ftqp.perturbation": Call(ftqp.perturbation, dict(fault), idx),
        "ftqp.jump": Call(ftqp.jump, {**fault, "u": np.zeros(5)}, idx),
        "ftqp.reduced_jacobian": Call(ftqp.reduced_jacobian, {"J": J, "locked": [1]}, idx),
        "ftqp.relative_manipulability": Call(ftqp.relative_manipulability, {"J": J, "locked": [1]}, idx),
        "ftqp.worst_case_dexterity": Call(ftqp.worst_case_dexterity, {"J": J, "r": 1}),
        "ftqp.joint_contributions": Call(ftqp.joint_contributions, {"J": J, "qd": QD}),
        "ftqp.map_all_faults": Call(ftqp.map_all_faults, {"J": J, "qd": QD, "size": 1}),
        "ftqp.single_fault_matrices": Call(ftqp.single_fault_matrices, {"J": J, "qd": QD}),
        "ftqp.solve_pinv": Call(ftqp.solve_pinv, {"J_H": J, "b": J @ QD, "rtol": 1e-12}),
        "ftqp.fault_sets": Call(lambda **k: list(ftqp.fault_sets(**k)), {"n": 5, "max_size": 2},
                                target=ftqp.fault_sets),
        "ftqp.Fault": Call(ftqp.Fault.of, {"n": 5, "locked": [1]}, idx, target=ftqp.Fault),
        "ftqp.Limits": Call(ftqp.Limits, {"qd_max": np.ones(5), "q": np.zeros(5), "q_min": -np.ones(5),
                                          "q_max": np.ones(5), "dt": 0.01, "qd_prev": np.zeros(5),
                                          "qdd_max": np.ones(5)}),
        "ftqp.BatchLimits": Call(ftqp.BatchLimits, {"qd_max": np.ones((4, 5)), "q": np.zeros((4, 5)),
                                                    "q_min": -np.ones(5), "q_max": np.ones(5), "dt": 0.01,
                                                    "qd_prev": np.zeros((4, 5)), "qdd_max": np.ones(5)}),
        "ftqp.Limits.from_arm": Call(ftqp.Limits.from_arm, {"arm": PANDA, "q": Q7, "dt": 1e-3,
                                                            "qd_prev": np.zeros(7)}),
        "ftqp.Limits.bounds": Call(LIM.bounds, {"qd": QD, "healthy": [0, 2, 3, 4]}, {"healthy": "indices"}),
        "ftqp.build": Call(ftqp.build, {**fault, "limits": LIM, "method": "weighted", "lam": 1e-3}, idx),
        "ftqp.solve": Call(ftqp.solve, {**fault, "limits": LIM, "solver": "daqp", "time_limit": 1.0,
                                        "initvals": np.zeros(5)}, idx),
        "ftqp.solve_problem": Call(ftqp.solve_problem, {"prob": prob, "solver": "daqp"}),
        "ftqp.solve_batch": Call(ftqp.solve_batch, {"J": np.stack([J] * 4), "qd": np.stack([QD] * 4),
                                                    "locked": MASK, "limits": LIM, "max_steps": 20}),
        "ftqp.QPProblem.load": Call(ftqp.QPProblem.load, {"path": str(saved)}, {"path": "path"}),
        "ftqp.QPProblem.save": Call(prob.save, {"path": str(FOLDER / "saved.npz")}, {"path": "path"}, out="path"),
        "ftqp.solvers": Call(ftqp.solvers, {}),
        "ftqp.DHArm": Call(ftqp.DHArm, {"a": np.ones(3), "alpha": np.zeros(3), "d": np.zeros(3),
                                        "convention": "standard", "q_min": -np.ones(3), "q_max": np.ones(3)}),
        "ftqp.DHArm.jacobian": Call(PANDA.jacobian, {"q": Q7, "frame": "ee", "rows": "xyz"}),
        "ftqp.DHArm.fk": Call(PANDA.fk, {"q": Q7}),
        "ftqp.DHArm.position": Call(PANDA.position, {"q": Q7}),
        "ftqp.DHArm.pose_and_jacobian": Call(PANDA.pose_and_jacobian, {"q": Q7, "frame": "base", "rows": "xyz"}),
        "ftqp.limits.braking_speed": Call(ftqp.limits.braking_speed, {"d": np.ones(3), "qdd_max": np.ones(3),
                                                                      "dt": 1e-3}),
        "ftqp.qp.kkt.certify": Call(kkt.certify, {"J_H": J[:, [0, 2, 3, 4]], "b": J[:, 1] * QD[1],
                                                  "lb": -np.ones(4), "ub": np.ones(4), "u": np.zeros(4),
                                                  "rtol": 1e-7}),
        "ftqp.arms.joint_box": Call(joint_box, {"arm": PANDA}),
        "ftqp.models.get": Call(ftqp.models.get, {"name": "panda"}),
        "ftqp.models.load": Call(ftqp.models.load, {"spec": "panda"}),
        "ftqp.controllers.make_controller": Call(controllers.make_controller, {"name": "mpc", "arm": PANDA,
                                                                              "solver": "daqp", "horizon": 3}),
        "ftqp.controllers.map_fault": Call(controllers.map_fault, {**fault, "strategy": "restart"}, idx),
        "ftqp.controllers.pinv_solve": Call(controllers.pinv_solve, {"A": J, "y": J @ QD}),
        "ftqp.controllers.MPCController": Call(controllers.MPCController, {"horizon": 3, "plugin": "qpoases",
                                                                          "jacobian": "plan", "target": "ramp",
                                                                          "fallback_solver": "daqp"}),
        "ftqp.controllers.MPCWeights": Call(controllers.MPCWeights, {"velocity": 1.0, "feedback": 2.0,
                                                                    "norm_floor": 0.1}),
        "ftqp.controllers.QPController": Call(controllers.QPController, {"solver": "daqp", "method": "weighted"}),
        "ftqp.simulation.simulate": Call(simulation.simulate, {"arm": PANDA, "trajectory": quintic, "q0": Q7,
                                                               "faults": [simulation.Lock(1, 0.01)],
                                                               "controller": "qp", "dt": 0.01, "feedback": 1.0,
                                                               "nominal": "resolved", "progress": False}),
        "ftqp.simulation.CartesianLine": Call(simulation.CartesianLine, {"p0": np.zeros(3), "p1": np.ones(3),
                                                                         "duration": 1.0}),
        "ftqp.simulation.JointQuintic": Call(simulation.JointQuintic, {"arm": PANDA, "q0": Q7, "q1": Q7 + 0.1,
                                                                       "duration": 1.0}),
        "ftqp.simulation.Trajectory.reference": Call(line.reference, {"t": np.linspace(0, 0.05, 4)}),
        "ftqp.simulation.Lock": Call(simulation.Lock, {"joint": 1, "time": 0.5}),
        "ftqp.simulation.parse_lock": Call(simulation.parse_lock, {"text": "2@0.5"}),
        "ftqp.simulation.quintic_time_law": Call(simulation.quintic_time_law, {"t": np.linspace(0, 1, 5),
                                                                               "duration": 1.0}),
        "ftqp.simulation.ik_position": Call(simulation.ik_position, {"arm": PANDA, "target": PANDA.position(Q7),
                                                                     "q0": Q7 + 0.01, "tol": 1e-8, "max_iter": 50,
                                                                     "damping": 0.01, "max_step": 0.3}),
        "ftqp.simulation.get_scenario": Call(simulation.get_scenario, {"name": "paper"}),
        "ftqp.atlas.Task": Call(lambda **k: atlas.Task(**k).checked(planar), {"rows": "xy", "frame": "base",
                                                                              "max_faults": 1, "speed": 1.0},
                                target=atlas.Task),
        "ftqp.atlas.evaluate": Call(atlas.evaluate, {"arm": planar, "q": np.zeros((4, 5)), "task": task}),
        "ftqp.atlas.compute_chunk": Call(atlas.compute_chunk, {"arm": planar, "task": task,
                                                               "sampler": atlas.Sampler.UNIFORM, "samples": 16,
                                                               "seed": 0, "chunk_size": 8, "count": 16,
                                                               "index": 1}),
        "ftqp.atlas.run_atlas": Call(atlas.run_atlas, {"arm": planar, "out": str(FOLDER / "run.zarr"),
                                                       "samples": 16, "sampler": "sobol", "seed": 0,
                                                       "chunk_size": 8, "rows": "xy", "progress": False},
                                     {"out": "path"}, out="out"),
        "ftqp.atlas.sample": Call(atlas.sample, {"sampler": atlas.Sampler.SOBOL, "arm": planar, "samples": 64,
                                                 "seed": 0, "start": 0, "stop": 8}),
        "ftqp.atlas.sample_count": Call(atlas.sample_count, {"sampler": atlas.Sampler.GRID, "samples": 64, "n": 2}),
        "ftqp.atlas.optimal_configuration": Call(atlas.optimal_configuration, {
            "arm": planar, "rows": "xy", "samples": 64, "refine": 1, "seed": 0, "starts": 4, "iterations": 3,
            "faults": [1], "min_manipulability": 0.0}, {"faults": "indices"}),
        "ftqp.atlas.open_atlas": Call(atlas.open_atlas, {"path": str(store)}, {"path": "path"}),
        "ftqp.simulation.run_scenario": Call(simulation.run_scenario, {"scenario": scenario, "controller": "qp"}),
        "ftqp.simulation.compute_metrics": Call(simulation.compute_metrics, {"res": run}),
        **_urdf_calls(),
    }


def _urdf_calls() -> dict[str, Call]:
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return {}
    ur5 = str(ftqp.models.ROBOTS["ur5"].file())
    return {"ftqp.models.robot": Call(ftqp.models.robot, {"name": "ur5", "qdd_max": np.ones(6)}),
            "ftqp.models.from_urdf": Call(ftqp.models.from_urdf, {"source": ur5, "tip": "tool0", "base": "base_link"}),
            "ftqp.models.URDFArm.jacobian": Call(ftqp.models.robot("ur5").jacobian, {"q": np.zeros(6), "rows": "xyz"})}


FOLDER = Path(tempfile.mkdtemp(prefix="ftqp-sweep-"))
atexit.register(shutil.rmtree, FOLDER, True)
CALLS = _calls()

MEANINGFUL = {
    ("ftqp.simulation.quintic_time_law", "t"): "3-D: times of any shape",
    ("ftqp.simulation.Trajectory.reference", "t"): "3-D: times of any shape",
}
"""(callable, argument) -> why a bad value that must raise elsewhere is valid there."""

NOT_SWEPT = {
    **dict.fromkeys(["BatchQPResult", "BatchResult", "MappingResult", "QPResult", "QPProblem", "StageResult",
                     "Attempt", "Metrics", "FaultRecord", "LimitViolation", "SimulationResult", "StepState", "Preview",
                     "Scenario", "Atlas", "AtlasRun", "OptimumResult"],
                    "a record ftqp builds (its inputs are swept where it is built)"),
    **dict.fromkeys(["Status", "MemberStatus", "Sampler"], "an enum"),
    **dict.fromkeys(["Controller", "Trajectory"], "an abstract base class"),
    "URDFArm": "built by from_urdf and robot, swept here",
}
"""Public classes that are not entry points, and why."""

MODULES = ("ftqp", "ftqp.qp", "ftqp.controllers", "ftqp.simulation", "ftqp.atlas", "ftqp.models")


def _cases():
    for name, call in CALLS.items():
        for arg in call.kwargs:
            for bad in BAD.get(call.kind(arg), {}):
                yield pytest.param(name, arg, bad, id=f"{name}:{arg}:{bad}")


@pytest.mark.parametrize(("name", "arg", "bad"), list(_cases()))
def test_bad_input_raises_a_typed_one_line_error(name, arg, bad):
    call = CALLS[name]
    make, must = BAD[call.kind(arg)][bad]
    kwargs = {**call.kwargs, arg: make(call.kwargs[arg]) if callable(make) else make}
    if call.out is not None and arg != call.out:
        kwargs[call.out] = str(FOLDER / f"out-{name}-{arg}-{bad}")
    try:
        call.f(**kwargs)
    except errors.FtqpError as exc:
        message = str(exc)
        assert message and "\n" not in message and len(message) < 400, repr(message)
        if call.out is not None and isinstance(kwargs[call.out], str) and kwargs[call.out]:
            assert not Path(kwargs[call.out]).exists(), f"{name} refused {arg}={bad} but left {kwargs[call.out]}"
    else:
        assert not must or (name, arg) in MEANINGFUL, f"{name}({arg}={bad}) returned instead of raising"


@pytest.mark.parametrize("name", list(CALLS))
def test_the_valid_calls_are_valid(name):
    """Each sweep starts from a call that works: a refusal is the bad value's, not the rest of the call's."""
    call = CALLS[name]
    kwargs = dict(call.kwargs)
    if call.out is not None:
        kwargs[call.out] = str(FOLDER / f"valid-{name}")
    call.f(**kwargs)


def _public(module_name: str):
    module = importlib.import_module(module_name)
    for attr in getattr(module, "__all__", [a for a in dir(module) if not a.startswith("_")]):
        obj = getattr(module, attr)
        if inspect.isclass(obj) and issubclass(obj, BaseException):
            continue
        if inspect.isfunction(obj) or inspect.isclass(obj):
            yield f"{module_name}.{attr}", obj


def test_every_public_callable_is_swept():
    """A public function or class of the swept modules has a valid call in CALLS, takes no input, or is listed in
    NOT_SWEPT with the reason; a new one must join the sweep."""
    swept = {id(c.target if c.target is not None else c.f) for c in CALLS.values()}
    swept |= {id(getattr(c.f, "__func__", None)) for c in CALLS.values()}
    missing = []
    for qualified, obj in (item for module in MODULES for item in _public(module)):
        name = qualified.rsplit(".", 1)[1]
        takes_input = bool(inspect.signature(obj).parameters)
        if id(obj) in swept or name in NOT_SWEPT or not takes_input:
            continue
        if name in ("robot", "from_urdf") and "ftqp.models.robot" not in CALLS:
            continue  # the urdf extra is not installed here
        missing.append(qualified)
    assert not missing, f"public callables without a valid call in CALLS: {missing}"
