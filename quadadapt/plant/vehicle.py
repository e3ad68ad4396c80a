"""The vehicle: Table 1 parameters, the "true" vehicle, and the compiled MuJoCo model.

Frames: world z up; body x forward, y left, z up. Units SI. The model file
``models/<model>/<model>.xml`` (``quadrotor``: the paper's Table 1 vehicle; ``crazyflie2``)
gives the visuals and the element names; :func:`build_model` loads it through ``MjSpec`` and
writes the parameters into it (mass properties, rotor positions and yaw signs, rotor limits and
lag, drag), so one file serves the viewer and every scenario. Ground truth is always read back
from the compiled ``MjModel`` (:class:`GroundTruth`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from quadadapt.assets import DEFAULT_MODEL, model_dir
from quadadapt.control.mixer import Mixer, rotor_layout
from quadadapt.errors import ParameterError

MODEL_DIR = model_dir()
VEHICLE_XML = MODEL_DIR / "quadrotor.xml"
SCENE_XML = MODEL_DIR / "scene.xml"

BODY = "quadrotor"
ROOT_JOINT = "root"
ROTORS = ("rotor1", "rotor2", "rotor3", "rotor4")
DRAG_ACTUATORS = ("drag_x", "drag_y", "drag_z")

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


def _vec(value, n: int, name: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise ParameterError(f"{name}: expected {n} numbers, got {list(np.asarray(value).reshape(-1))}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: must be finite, got {arr.tolist()}")
    return tuple(float(x) for x in arr)


def _positive(value: float, name: str) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name}: must be a positive number, got {value!r}")
    return float(value)


def check_inertia_tensor(tensor_kg_m2: np.ndarray, name: str) -> None:
    """Reject a tensor that no rigid body can have: asymmetric, not positive definite, or with
    principal moments that break a triangle inequality (``A + B >= C``, cyclic)."""
    t = np.asarray(tensor_kg_m2, dtype=float)
    if t.shape != (3, 3) or not np.all(np.isfinite(t)):
        raise ParameterError(f"{name}: must be a finite 3x3 tensor, got {t.tolist()}")
    if not np.allclose(t, t.T, rtol=0, atol=1e-15):
        raise ParameterError(f"{name}: tensor is not symmetric: {t.tolist()}")
    eig = np.linalg.eigvalsh(t)
    if np.any(eig <= 0):
        raise ParameterError(
            f"{name}: tensor is not positive definite (principal moments {np.round(eig, 8).tolist()} kg·m²)"
        )
    labels = ("Ix", "Iy", "Iz")
    diag = np.diag(t)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        if diag[j] + diag[k] < diag[i] * (1 - 1e-12):
            raise ParameterError(
                f"{name}: breaks the triangle inequality {labels[j]} + {labels[k]} >= {labels[i]} "
                f"({diag[j]:.6g} + {diag[k]:.6g} < {diag[i]:.6g} kg·m²)"
            )
    # With products of inertia the condition that physics (and MuJoCo's compiler) imposes is on
    # the principal moments.
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        if eig[j] + eig[k] < eig[i] * (1 - 1e-12):
            raise ParameterError(
                f"{name}: principal moments {np.round(eig, 8).tolist()} kg·m² break a triangle inequality"
            )


@dataclass(frozen=True)
class VehicleParams:
    """Nominal vehicle: what the controller believes. The defaults are the paper's Table 1 (plus
    SPEC §2's choices); another model (``crazyflie2``) comes from its params.yaml through
    config/ (quadadapt.config.vehicle_models), with its MJCF folder, rotor positions and yaw signs."""

    mass_kg: float = 0.52
    gravity_m_s2: float = 9.8
    drag_kt_n_s_m: float = 0.95
    arm_length_m: float = 0.205
    rotor_drag_factor_d: float = 7.5e-7  # N·m·s², rotor torque d·Ω²
    thrust_factor_b: float = 3.13e-5  # N·s², rotor thrust b·Ω² (choice: OS4 value)
    inertia_kg_m2: tuple[float, float, float] = (0.0069, 0.0069, 0.0129)
    # c (m): yaw reaction torque per newton of rotor thrust; None = d/b.
    torque_to_thrust_m: float | None = None
    # The MJCF folder models/<model>/ (visuals, element names).
    model: str = DEFAULT_MODEL
    # Rotor i's position (4 x (x, y, z), m, body axes) at the model's own arm length, and the sign
    # s_i of its reaction torque s_i·c·f_i about body +z; None = SPEC §2's X layout (rotor_layout).
    rotor_positions_m: tuple[tuple[float, float, float], ...] | None = None
    yaw_signs: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("mass_kg", "gravity_m_s2", "arm_length_m", "rotor_drag_factor_d", "thrust_factor_b"):
            _positive(getattr(self, name), f"vehicle.{name}")
        if not (math.isfinite(self.drag_kt_n_s_m) and self.drag_kt_n_s_m >= 0):
            raise ParameterError(f"vehicle.drag_kt_n_s_m: must be >= 0, got {self.drag_kt_n_s_m!r}")
        if self.torque_to_thrust_m is not None:
            _positive(self.torque_to_thrust_m, "vehicle.torque_to_thrust_m")
        inertia = _vec(self.inertia_kg_m2, 3, "vehicle.inertia_kg_m2")
        object.__setattr__(self, "inertia_kg_m2", inertia)
        check_inertia_tensor(np.diag(inertia), "vehicle.inertia_kg_m2")
        if (self.rotor_positions_m is None) != (self.yaw_signs is None):
            raise ParameterError("vehicle.rotor_positions_m: give rotor positions and yaw signs together, or neither")
        if self.rotor_positions_m is not None:
            rows = np.asarray(self.rotor_positions_m, dtype=float)
            if rows.shape != (4, 3) or not np.all(np.isfinite(rows)) or not np.any(rows[:, :2]):
                raise ParameterError(f"vehicle.rotor_positions_m: expected 4 finite (x, y, z) off the z axis, "
                                     f"got {np.asarray(self.rotor_positions_m).tolist()}")
            object.__setattr__(self, "rotor_positions_m", tuple(tuple(float(x) for x in r) for r in rows))
            signs = _vec(self.yaw_signs, 4, "vehicle.yaw_signs")
            if sorted(signs) != [-1.0, -1.0, 1.0, 1.0]:
                raise ParameterError(f"vehicle.yaw_signs: expected two +1 and two -1, got {list(signs)}")
            object.__setattr__(self, "yaw_signs", signs)

    @property
    def yaw_coeff_m(self) -> float:
        """c: yaw reaction torque per newton of rotor thrust (m); torque_to_thrust_m, else d/b."""
        if self.torque_to_thrust_m is not None:
            return self.torque_to_thrust_m
        return self.rotor_drag_factor_d / self.thrust_factor_b

    def rotor_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotor positions (4, 3) in body axes (m) and yaw signs (4,): the model's layout scaled
        radially to ``arm_length_m`` (unchanged at the model's own), or SPEC §2's X layout."""
        if self.rotor_positions_m is None:
            return rotor_layout(self.arm_length_m)
        positions = np.array(self.rotor_positions_m, dtype=float)
        own = math.fsum(math.hypot(x, y) for x, y, _ in self.rotor_positions_m) / 4.0
        if self.arm_length_m != own:
            positions[:, :2] *= self.arm_length_m / own
        return positions, np.array(self.yaw_signs, dtype=float)

    @property
    def hover_thrust_per_rotor_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2 / 4.0


@dataclass(frozen=True)
class Perturbation:
    """How the true vehicle differs from the nominal one.

    inertia_scale: per-axis factors on the nominal (Ix, Iy, Iz); ignored if inertia_kg_m2 is set.
    inertia_kg_m2: absolute true (Ix, Iy, Iz), body axes.
    products_kg_m2: products of inertia (Ixy, Ixz, Iyz) of the true tensor, body axes.
    com_offset_m: CoM position in the body frame (m).
    mass_scale / mass_kg: true mass as a factor on nominal, or absolute (mass_kg wins).
    """

    inertia_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    inertia_kg_m2: tuple[float, float, float] | None = None
    products_kg_m2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass_scale: float = 1.0
    mass_kg: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia_scale", _vec(self.inertia_scale, 3, "vehicle.perturbation.inertia_scale"))
        if self.inertia_kg_m2 is not None:
            object.__setattr__(self, "inertia_kg_m2", _vec(self.inertia_kg_m2, 3, "vehicle.perturbation.inertia_kg_m2"))
        object.__setattr__(self, "products_kg_m2", _vec(self.products_kg_m2, 3, "vehicle.perturbation.products_kg_m2"))
        object.__setattr__(self, "com_offset_m", _vec(self.com_offset_m, 3, "vehicle.perturbation.com_offset_m"))
        if self.mass_kg is not None:
            _positive(self.mass_kg, "vehicle.perturbation.mass_kg")
        _positive(self.mass_scale, "vehicle.perturbation.mass_scale")

    def mass(self, nominal: VehicleParams) -> float:
        return self.mass_kg if self.mass_kg is not None else nominal.mass_kg * self.mass_scale

    def inertia_tensor(self, nominal: VehicleParams) -> np.ndarray:
        """The requested true inertia tensor (3, 3) about the CoM, body axes (kg·m²)."""
        diag = (
            np.array(self.inertia_kg_m2)
            if self.inertia_kg_m2 is not None
            else np.array(nominal.inertia_kg_m2) * np.array(self.inertia_scale)
        )
        ixy, ixz, iyz = self.products_kg_m2
        return np.array([[diag[0], ixy, ixz], [ixy, diag[1], iyz], [ixz, iyz, diag[2]]])


@dataclass(frozen=True)
class RotorParams:
    """Rotor actuation.

    mode: ``ideal`` applies commanded thrusts exactly and at once, of either sign (the paper's
    model); ``limited`` clips each thrust to ``[0, f_max]`` and lags it with a first-order motor
    of time constant ``tau_m_s`` (0 = no lag).
    f_max_n: per-rotor limit; default ``thrust_to_weight · m·g / 4``.
    """

    mode: str = "limited"
    thrust_to_weight: float = 2.5
    f_max_n: float | None = None
    tau_m_s: float = 0.02

    def __post_init__(self) -> None:
        if self.mode not in ("ideal", "limited"):
            raise ParameterError(f"rotors.mode: must be 'ideal' or 'limited', got {self.mode!r}")
        _positive(self.thrust_to_weight, "rotors.thrust_to_weight")
        if self.f_max_n is not None:
            _positive(self.f_max_n, "rotors.f_max_n")
        if not (math.isfinite(self.tau_m_s) and self.tau_m_s >= 0):
            raise ParameterError(f"rotors.tau_m_s: must be >= 0, got {self.tau_m_s!r}")

    def max_thrust_n(self, nominal: VehicleParams) -> float | None:
        if self.mode == "ideal":
            return None
        if self.f_max_n is not None:
            return self.f_max_n
        return self.thrust_to_weight * nominal.hover_thrust_per_rotor_n


@dataclass(frozen=True)
class GroundTruth:
    """The true vehicle as MuJoCo simulates it, read from the compiled model.

    inertia_kg_m2: full tensor (3, 3) about the CoM in body axes; ``diag_kg_m2`` its diagonal.
    com_m: CoM in the body frame. ``w1`` = diag of W1 from the diagonal (paper (3)).
    """

    mass_kg: float
    com_m: np.ndarray
    inertia_kg_m2: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, body: str = BODY) -> GroundTruth:
        b = model.body(body).id
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[b])
        rot = rot.reshape(3, 3)
        tensor = rot @ np.diag(model.body_inertia[b]) @ rot.T
        return cls(float(model.body_mass[b]), model.body_ipos[b].copy(), tensor)

    @property
    def diag_kg_m2(self) -> np.ndarray:
        return np.diag(self.inertia_kg_m2).copy()

    @property
    def w1(self) -> np.ndarray:
        ix, iy, iz = self.diag_kg_m2
        return np.array([(iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz])


def _principal_axes(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) and the w-first quaternion of the principal frame in body axes."""
    if np.count_nonzero(tensor - np.diag(np.diag(tensor))) == 0:
        return np.diag(tensor).copy(), np.array([1.0, 0.0, 0.0, 0.0])
    moments, axes = np.linalg.eigh(tensor)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, axes.reshape(-1))
    return moments, quat


@dataclass
class Vehicle:
    """A compiled quadrotor: spec, model, element ids, and its ground truth."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    nominal: VehicleParams
    rotors: RotorParams
    truth: GroundTruth
    rotor_ids: np.ndarray = field(repr=False)
    max_thrust_n: float | None

    def __post_init__(self) -> None:
        # Everything by name: a second stateful actuator or joint must not shift what we read.
        m = self.model
        joint = m.joint(ROOT_JOINT)
        self.qpos_adr = int(joint.qposadr[0])
        self.qvel_adr = int(joint.dofadr[0])
        adr = m.actuator_actadr[self.rotor_ids]
        self.rotor_act_adr: np.ndarray | None = None if np.any(adr < 0) else adr.astype(int)

    def new_data(self, keyframe: str | None = "hover") -> mujoco.MjData:
        data = mujoco.MjData(self.model)
        if keyframe is not None:
            mujoco.mj_resetDataKeyframe(self.model, data, self.model.key(keyframe).id)
        return data

    def set_rotor_thrusts(self, data: mujoco.MjData, thrust_n: np.ndarray) -> np.ndarray:
        """Write rotor commands (4,) in N; returns a bool mask (4,) of commands clipped to the
        rotors' range (always False for ideal rotors)."""
        thrust_n = np.asarray(thrust_n, dtype=float)
        if self.max_thrust_n is None:
            data.ctrl[self.rotor_ids] = thrust_n
            return np.zeros(4, dtype=bool)
        clipped = np.clip(thrust_n, 0.0, self.max_thrust_n)
        data.ctrl[self.rotor_ids] = clipped
        return clipped != thrust_n

    def rotor_forces_n(self, data: mujoco.MjData) -> np.ndarray:
        """Thrust of each rotor (after lag and limits), N, as of the last evaluation of the
        dynamics: after ``mj_step`` that is the start of the step just taken."""
        return data.actuator_force[self.rotor_ids].copy()

    def to_xml(self) -> str:
        """This vehicle's compiled model, as it is now, as MJCF that re-reads to the same model.

        The model is the one the flight edits in place (events write mass properties, the CoM
        site and actuator gains into it), so after a flight this is the vehicle at its end.
        ``MjSpec.to_xml`` alone is not enough: it writes the start spec, at 6 significant
        digits, and omits what equals a default or a default class (an identity inertial
        ``quat``, a site at the origin, a gain held by the ``rotor`` class). :func:`exact_xml`
        writes every such field explicitly from the compiled model, with 17 digits."""
        return exact_xml(self.spec.to_xml(), self.model)


def _digits(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.atleast_1d(values))


_ORIENTATIONS = ("quat", "axisangle", "xyaxes", "zaxis", "euler")
# Numeric <option> attributes, each the model.opt field of the same name.
_OPTION_FIELDS = ("timestep", "impratio", "tolerance", "ls_tolerance", "noslip_tolerance", "ccd_tolerance",
                  "gravity", "wind", "magnetic", "density", "viscosity", "o_margin", "o_solref", "o_solimp",
                  "o_friction")
_INTEGRATOR_NAMES = {int(INTEGRATORS["euler"]): "Euler", int(INTEGRATORS["rk4"]): "RK4",
                     int(INTEGRATORS["implicit"]): "implicit", int(INTEGRATORS["implicitfast"]): "implicitfast"}


def _enum_name(enum, value: int, prefix: str) -> str:
    """MJCF keyword of a MuJoCo enum value (``mjDYN_FILTEREXACT`` -> ``filterexact``)."""
    for name, member in enum.__members__.items():
        if int(member) == int(value):
            return name[len(prefix):].lower()
    raise ParameterError(f"vehicle: no MJCF keyword for {enum.__name__} value {value}")


def exact_xml(xml: str, model: mujoco.MjModel) -> str:
    """``xml`` (the spec's MJCF) with every field that the dynamics or a replay read written
    explicitly from the compiled ``model`` at full precision: options, the pose and mass
    properties of every named body, the pose and size of every named geom and site, the pose
    of every named camera and light, every
    actuator's transmission, ranges and dynamics/gain/bias (on the element, so no default class
    can override them) and the keyframes. Re-read with ``MjModel.from_xml_string`` it compiles
    to ``model`` in every array (bit for bit in tests/test_model_export.py; the compiler
    re-normalises quaternions, which may move a last bit)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)

    def put(elem, attr: str, values) -> None:
        elem.set(attr, _digits(np.asarray(values, dtype=float).reshape(-1)))

    def pose(elem, pos, quat) -> None:
        for attr in ("fromto", *_ORIENTATIONS):
            elem.attrib.pop(attr, None)
        put(elem, "pos", pos)
        put(elem, "quat", quat)

    option = root.find("option")
    if option is None:
        option = ET.Element("option")
        root.insert(0, option)
    for name in _OPTION_FIELDS:
        put(option, name, getattr(model.opt, name))
    option.set("integrator", _INTEGRATOR_NAMES[int(model.opt.integrator)])

    obj = mujoco.mjtObj
    for body in root.iter("body"):
        b = mujoco.mj_name2id(model, obj.mjOBJ_BODY, body.get("name", ""))
        if b <= 0:
            continue
        pose(body, model.body_pos[b], model.body_quat[b])
        inertial = body.find("inertial")
        if inertial is None:
            if model.body_mass[b] <= 0:
                continue
            inertial = ET.Element("inertial")
            body.insert(0, inertial)
        inertial.attrib.pop("fullinertia", None)
        pose(inertial, model.body_ipos[b], model.body_iquat[b])
        put(inertial, "mass", model.body_mass[b])
        put(inertial, "diaginertia", model.body_inertia[b])
    for tag, kind, prefix in (("geom", obj.mjOBJ_GEOM, "geom"), ("site", obj.mjOBJ_SITE, "site")):
        for elem in root.iter(tag):
            i = mujoco.mj_name2id(model, kind, elem.get("name", ""))
            if i >= 0:
                pose(elem, getattr(model, f"{prefix}_pos")[i], getattr(model, f"{prefix}_quat")[i])
                put(elem, "size", getattr(model, f"{prefix}_size")[i])
    for elem in root.iter("camera"):  # the scene's chase camera (what a video sees)
        i = mujoco.mj_name2id(model, obj.mjOBJ_CAMERA, elem.get("name", ""))
        if i >= 0:
            pose(elem, model.cam_pos[i], model.cam_quat[i])
    for elem in root.iter("light"):
        i = mujoco.mj_name2id(model, obj.mjOBJ_LIGHT, elem.get("name", ""))
        if i >= 0:
            put(elem, "pos", model.light_pos[i])
            put(elem, "dir", model.light_dir[i])
    actuators = root.find("actuator")
    for elem in actuators if actuators is not None else []:
        i = mujoco.mj_name2id(model, obj.mjOBJ_ACTUATOR, elem.get("name", ""))
        if i < 0:
            continue
        for attr in ("gear", "ctrlrange", "forcerange", "actrange"):
            put(elem, attr, getattr(model, f"actuator_{attr}")[i])
        for attr in ("ctrllimited", "forcelimited", "actlimited"):
            elem.set(attr, "true" if getattr(model, f"actuator_{attr}")[i] else "false")
        if elem.tag == "general":  # the shortcut elements (motor, position, ...) take no raw parameters
            for attr in ("dynprm", "gainprm", "biasprm"):
                put(elem, attr, getattr(model, f"actuator_{attr}")[i])
            elem.set("dyntype", _enum_name(mujoco.mjtDyn, model.actuator_dyntype[i], "mjDYN_"))
            elem.set("gaintype", _enum_name(mujoco.mjtGain, model.actuator_gaintype[i], "mjGAIN_"))
            elem.set("biastype", _enum_name(mujoco.mjtBias, model.actuator_biastype[i], "mjBIAS_"))
    keyframe = root.find("keyframe")
    for elem in keyframe if keyframe is not None else []:
        i = mujoco.mj_name2id(model, obj.mjOBJ_KEY, elem.get("name", ""))
        if i < 0:
            continue
        put(elem, "time", model.key_time[i])
        for attr in ("qpos", "qvel", "act", "ctrl", "mpos", "mquat"):
            values = getattr(model, f"key_{attr}")[i]
            if values.size:
                put(elem, attr, values)
    return ET.tostring(root, encoding="unicode") + "\n"


def build_model(
    nominal: VehicleParams | None = None,
    perturbation: Perturbation | None = None,
    rotors: RotorParams | None = None,
    *,
    timestep_s: float = 1e-4,
    integrator: str = "rk4",
    scene: bool = False,
    start_pos_m: tuple[float, float, float] = (0.0, 0.0, 1.0),
    general_inertia: bool = False,
) -> Vehicle:
    """Compile the true vehicle: nominal parameters, perturbed, with the given rotor mode, from
    the nominal model's MJCF (``models/<nominal.model>/``) with its rotor geometry
    (:meth:`VehicleParams.rotor_geometry`).

    ``scene=True`` loads ``scene.xml`` (floor, light, chase camera) instead of the bare vehicle.
    ``general_inertia=True`` compiles the body's mass matrix in its general (dense 6×6) form
    even when its CoM is at the body origin and its principal axes are the body axes. MuJoCo's
    compiler otherwise stores such a "simple" body's mass matrix as a diagonal, and that storage
    cannot be changed on the compiled model: a mid-flight event that moves the CoM or turns the
    axes (:func:`quadadapt.events.plant.moves_inertial_frame`) needs the general form. It
    changes no physics, only the last bits of the floating-point results.
    """
    nominal = nominal or VehicleParams()
    perturbation = perturbation or Perturbation()
    rotors = rotors or RotorParams()
    if integrator not in INTEGRATORS:
        raise ParameterError(f"simulation.integrator: must be one of {sorted(INTEGRATORS)}, got {integrator!r}")
    _positive(timestep_s, "simulation.timestep_s")

    mass = perturbation.mass(nominal)
    tensor = perturbation.inertia_tensor(nominal)
    check_inertia_tensor(tensor, "vehicle.perturbation.inertia_kg_m2")
    moments, iquat = _principal_axes(tensor)
    com = np.array(perturbation.com_offset_m)

    folder = model_dir(nominal.model)
    path = folder / ("scene.xml" if scene else f"{nominal.model}.xml")
    if not path.is_file():
        raise ParameterError(f"vehicle: model file {path} not found; the installation is incomplete: reinstall quadadapt the way it was installed (in a clone: pip install -e .)")
    spec = mujoco.MjSpec.from_file(str(path))
    spec.option.timestep = timestep_s
    spec.option.integrator = INTEGRATORS[integrator]
    spec.option.gravity = [0.0, 0.0, -nominal.gravity_m_s2]
    # No geom of the vehicle collides (contype = conaffinity = 0: it flies, and a crash is a
    # divergence, not a contact), so the collision pass would run its broad phase for nothing:
    # 0.4-1.3 µs of an 8-10 µs RK4 step, more in flight than at rest. Off, the physics is the same.
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)

    body = spec.body(BODY)
    body.pos = list(start_pos_m)
    body.explicitinertial = True
    body.mass = mass
    body.ipos = com
    body.iquat = iquat
    body.inertia = moments
    if general_inertia:
        body.simple = False
    spec.site("com").pos = com

    positions, spins = nominal.rotor_geometry()
    f_max = rotors.max_thrust_n(nominal)
    for i, (name, r_b, s) in enumerate(zip(ROTORS, positions, spins), start=1):
        spec.site(name).pos = r_b
        spec.geom(f"arm{i}").fromto = [0.0, 0.0, 0.0, r_b[0], r_b[1], 0.0]
        for geom in (f"motor{i}", f"{name}_disc"):
            g = spec.geom(geom)
            g.pos = [r_b[0], r_b[1], g.pos[2]]
        act = spec.actuator(name)
        act.gear = [0.0, 0.0, 1.0, 0.0, 0.0, s * nominal.yaw_coeff_m]
        if f_max is None:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.dyntype = mujoco.mjtDyn.mjDYN_NONE
        else:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [0.0, f_max]
            if rotors.tau_m_s > 0:
                # filterexact is exact for Euler and the implicit integrators, but RK4 feeds it the
                # stage-averaged act_dot (an effective τ + h/2); plain filter under RK4 follows
                # the first-order lag to ~1e-9 (tested for every integrator).
                exact = integrator != "rk4"
                act.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT if exact else mujoco.mjtDyn.mjDYN_FILTER
                act.dynprm[0] = rotors.tau_m_s
            else:
                act.dyntype = mujoco.mjtDyn.mjDYN_NONE
    for name in DRAG_ACTUATORS:
        spec.actuator(name).biasprm[2] = -nominal.drag_kt_n_s_m

    hover = spec.key("hover")
    hover_n = mass * nominal.gravity_m_s2 / 4.0
    hover.qpos = [*start_pos_m, 1.0, 0.0, 0.0, 0.0]
    hover.ctrl = [hover_n] * 4 + [0.0] * len(DRAG_ACTUATORS)
    lagged = f_max is not None and rotors.tau_m_s > 0
    hover.act = [hover_n] * 4 if lagged else []

    try:
        model = spec.compile()
    except ValueError as exc:  # MuJoCo's compiler message is multi-line; keep the first line
        raise ParameterError(f"vehicle: MuJoCo rejected the model: {str(exc).splitlines()[0]}") from None
    rotor_ids = np.array([model.actuator(n).id for n in ROTORS])
    return Vehicle(spec, model, nominal, rotors, GroundTruth.from_model(model), rotor_ids, f_max)


def nominal_mixer(nominal: VehicleParams, rotors: RotorParams) -> Mixer:
    """The mixer the controller uses: the nominal rotor geometry (the model's positions and yaw
    signs, or SPEC §2's X layout), and the rotors' thrust range."""
    positions, spins = nominal.rotor_geometry()
    f_max = rotors.max_thrust_n(nominal)
    if f_max is None:
        return Mixer(positions, spins, nominal.yaw_coeff_m)
    return Mixer(positions, spins, nominal.yaw_coeff_m, 0.0, f_max)
