"""Mid-flight changes of the true vehicle, applied to the compiled MuJoCo model (never to the
controller): payload attach/drop, inertia step, rotor thrust loss.

Mass properties: the new (mass, CoM, inertia tensor about the CoM, body axes) is computed here,
written to ``body_mass``/``body_ipos``/``body_inertia``/``body_iquat`` (principal moments and
axes, as the builder writes them) and made effective with ``mj_setConst`` (the free body's
cached ``dof_M0`` otherwise keeps the old inertia). ``mj_setConst`` overwrites ``qpos`` with
``qpos0``, so the position is saved and put back; nothing else is recomputed here (the next
``mj_step`` does), so the accelerometer reading stays that of the last acceleration evaluation,
as in a batch. The drag site ``com`` follows the CoM (drag acts at the CoM).

Storage: MuJoCo's compiler keeps the mass matrix of a body whose inertial frame is its own frame
as a diagonal, and ``mj_setConst`` cannot give it the off-diagonal terms a moved CoM or turned
axes need. A flight whose events do that is compiled with a general mass matrix
(:func:`moves_inertial_frame`, ``build_model(general_inertia=True)``); :func:`check_storage`
refuses the edit otherwise.

Momentum: the joint velocities are kept, so every material point of the vehicle keeps its
velocity across the event (the free joint's linear velocity is that of the body origin, its
angular velocity the body's). The momentum of the mass that stays is therefore continuous; a
dropped payload leaves with its own momentum, an attached one joins moving with the vehicle.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import mujoco
import numpy as np

from quadadapt.plant.vehicle import BODY, GroundTruth, _principal_axes, check_inertia_tensor

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class MassProperties(NamedTuple):
    mass_kg: float
    com_m: np.ndarray  # body frame
    inertia_kg_m2: np.ndarray  # (3, 3) about the CoM, body axes

    @classmethod
    def of(cls, truth: GroundTruth) -> "MassProperties":
        return cls(float(truth.mass_kg), np.array(truth.com_m, dtype=float), np.array(truth.inertia_kg_m2, dtype=float))


def _shift(d: np.ndarray) -> np.ndarray:
    """Parallel-axis term per unit mass: |d|²·1 − d·dᵀ."""
    d = np.asarray(d, dtype=float)
    return float(d @ d) * np.eye(3) - np.outer(d, d)


def with_payload(props: MassProperties, mass_kg: float, com_m, inertia_kg_m2, sign: int) -> MassProperties:
    """The vehicle with a rigid payload added (sign = +1) or removed (sign = −1); the payload's
    inertia is about its own CoM, body axes (a (3,) diagonal or (3, 3))."""
    p_inertia = np.asarray(inertia_kg_m2, dtype=float)
    if p_inertia.shape == (3,):
        p_inertia = np.diag(p_inertia)
    r_p = np.asarray(com_m, dtype=float)
    m0, c0, i0 = props
    m1 = m0 + sign * mass_kg
    if m1 <= 0:
        raise ValueError(f"a payload of {mass_kg:g} kg cannot be dropped from a vehicle of {m0:g} kg")
    c1 = (m0 * c0 + sign * mass_kg * r_p) / m1
    # Everything about the new CoM: the vehicle's tensor shifted, the payload's shifted, summed.
    i1 = i0 + m0 * _shift(c0 - c1) + sign * (p_inertia + mass_kg * _shift(r_p - c1))
    i1 = 0.5 * (i1 + i1.T)
    check_inertia_tensor(i1, "events: the vehicle after the payload event")
    return MassProperties(m1, c1, i1)


def with_inertia_scale(props: MassProperties, scale) -> MassProperties:
    """Diagonal entries multiplied by ``scale`` (D·I·D with D = diag(√scale): stays a tensor)."""
    d = np.diag(np.sqrt(np.asarray(scale, dtype=float)))
    i1 = d @ props.inertia_kg_m2 @ d
    check_inertia_tensor(i1, "events: the vehicle after the inertia step")
    return MassProperties(props.mass_kg, props.com_m.copy(), i1)


def body_problem(props: MassProperties, min_mass_kg: float, max_mass_kg: float, min_moment_kg_m2: float,
                 max_moment_kg_m2: float) -> str | None:
    """Why no rigid body (or none the model and MuJoCo handle) has these mass properties, or
    None. Stricter than the flight's own check (a relative margin of 1e-9 on the triangle
    inequalities, against the roundoff between a scenario's numbers and the compiled model's)."""
    m = float(props.mass_kg)
    if not m >= min_mass_kg:
        return f"leaves {m:.6g} kg, below the {min_mass_kg:g} kg a vehicle must keep"
    if m > max_mass_kg:
        return f"leaves {m:.6g} kg, above the {max_mass_kg:g} kg a vehicle may have"
    tensor = 0.5 * (props.inertia_kg_m2 + props.inertia_kg_m2.T)
    if not np.all(np.isfinite(tensor)):
        return "leaves a non-finite inertia"
    eig = np.linalg.eigvalsh(tensor)
    shown = np.round(eig, 10).tolist()
    if eig[0] < min_moment_kg_m2:
        return (f"leaves principal moments {shown} kg·m², below the {min_moment_kg_m2:g} kg·m² a rigid body of this "
                "model must keep" if eig[0] > 0 else f"leaves principal moments {shown} kg·m²: no rigid body has a "
                "moment <= 0")
    if eig[2] > max_moment_kg_m2:
        return f"leaves principal moments {shown} kg·m², above the {max_moment_kg_m2:g} kg·m² the model allows"
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        if eig[j] + eig[k] < eig[i] * (1 + 1e-9):
            if eig[j] + eig[k] >= eig[i] * (1 - 1e-12) and np.count_nonzero(tensor - np.diag(np.diag(tensor))) == 0:
                continue  # a flat body (A + B = C) exactly: allowed, as the flight allows it
            return (f"leaves principal moments {shown} kg·m², which break the triangle inequality A + B >= C "
                    "(no rigid body has them)")
    return None


def payload_problem(inertia_kg_m2) -> str | None:
    """Why a payload's own moments (about its CoM) belong to no rigid body, or None."""
    a, b, c = (float(x) for x in inertia_kg_m2)
    for x, y, z, labels in ((a, b, c, "Ix + Iy >= Iz"), (b, c, a, "Iy + Iz >= Ix"), (c, a, b, "Iz + Ix >= Iy")):
        if x + y < z * (1 - 1e-12):
            return f"breaks the triangle inequality {labels} ({x:.6g} + {y:.6g} < {z:.6g} kg·m²): no rigid body has these moments"
    return None


def model_fields(props: MassProperties) -> dict[str, np.ndarray]:
    """The compiled model's body fields for these mass properties."""
    moments, iquat = _principal_axes(props.inertia_kg_m2)
    return {"mass": np.array([props.mass_kg]), "ipos": props.com_m.copy(), "inertia": moments, "iquat": iquat}


def in_body_frame(props: MassProperties) -> bool:
    """Whether the inertial frame is the body frame: CoM at the origin, principal axes = body
    axes (exactly: what MuJoCo's compiler tests to store the mass matrix as a diagonal)."""
    f = model_fields(props)
    return not np.any(f["ipos"]) and np.array_equal(f["iquat"], _IDENTITY)


def moves_inertial_frame(start: MassProperties, events: Iterable) -> bool:
    """Whether the mass-property events (``payload``, ``inertia_step``), applied in order from
    ``start``, ever leave the inertial frame off the body frame; the vehicle must then be
    compiled with ``build_model(general_inertia=True)`` (see :func:`check_storage`). The replay
    stops at an event that cannot be applied (the flight reports that event)."""
    props = start
    for event in events:
        try:
            if event.type == "payload":
                sign = 1 if event.action == "attach" else -1
                props = with_payload(props, event.mass_kg, event.com_m, event.inertia_kg_m2, sign)
            elif event.type == "inertia_step":
                props = with_inertia_scale(props, event.inertia_scale)
            else:
                continue
        except ValueError:  # a domain error too (QuadadaptError subclasses ValueError)
            return False
        if not in_body_frame(props):
            return True
    return False


def check_storage(model: mujoco.MjModel, props: MassProperties, body: str = BODY) -> None:
    """Refuse mass properties that the compiled model cannot represent: a body compiled
    "simple" keeps a diagonal mass matrix (``dof_simplenum``, and the sparsity of ``M``), which
    ``mj_setConst`` does not rebuild, so a CoM off its origin or turned axes would be simulated
    without the coupling terms (the angular acceleration ~10 % off after a 0.1 kg payload 2 cm
    from the centre)."""
    b = model.body(body).id
    simple = model.body_dofnum[b] > 0 and model.dof_simplenum[model.body_dofadr[b]] > 0
    if simple and not in_body_frame(props):
        raise RuntimeError("events: the vehicle was compiled with a diagonal mass matrix and an event moves its "
                           "CoM or principal axes; build it with build_model(general_inertia=True)")


def apply_mass_properties(model: mujoco.MjModel, data: mujoco.MjData, props: MassProperties, body: str = BODY) -> None:
    """Write the mass properties into one compiled model and make them effective, keeping the state."""
    check_storage(model, props, body)
    b = model.body(body).id
    f = model_fields(props)
    model.body_mass[b] = f["mass"][0]
    model.body_ipos[b] = f["ipos"]
    model.body_inertia[b] = f["inertia"]
    model.body_iquat[b] = f["iquat"]
    model.site_pos[model.site("com").id] = f["ipos"]
    if not in_body_frame(props):
        # The compiler's shortcuts for an inertial frame equal to the body frame no longer hold
        # (check_storage made sure the mass matrix was compiled in its general form).
        model.body_simple[b], model.body_sameframe[b] = 0, 0
    qpos = data.qpos.copy()
    mujoco.mj_setConst(model, data)
    data.qpos[:] = qpos  # the next mj_step recomputes everything that depends on the model


def scale_rotor(model: mujoco.MjModel, rotor: str, factor: float) -> None:
    """A rotor's force (thrust and reaction torque, both through its gear) scaled by ``factor``."""
    model.actuator_gainprm[model.actuator(rotor).id, 0] *= factor
