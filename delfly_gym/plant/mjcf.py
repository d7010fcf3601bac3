"""The MuJoCo models of the tunnel, built from the shipped MJCF asset with ``mujoco.MjSpec``.

Two models: the *physics* model steps a batch of vehicles and holds nothing but what the
dynamics need (one free body per vehicle with the template's inertia; no geometry, cameras or
lights: the vehicles touch nothing, the aerodynamics are applied as wrenches, and every geom
costs ``mj_step`` its pose at every substep); the *render* model is the whole asset with one
vehicle (wings, tail, markers, the nozzle, the PIV sheet, the cameras), posed from a vehicle
of the physics model when a frame is drawn.
"""

from __future__ import annotations

import math
from importlib import resources

import mujoco
import numpy as np

ASSET = "assets/delfly_tunnel.xml"
VEHICLE_BODY = "delfly"
CAMERAS = ("track", "side", "behind", "wide")
"""The render scene's cameras (see the asset): following the vehicle, the paper's side view,
upstream through the PIV sheet, the whole test section."""


def tunnel_spec() -> mujoco.MjSpec:
    """The asset as an editable spec: the tunnel and one vehicle (body ``delfly``)."""
    return mujoco.MjSpec.from_string(resources.files("delfly_gym").joinpath(ASSET).read_text())


def render_model(width: int = 640, height: int = 480) -> mujoco.MjModel:
    """The whole scene with one vehicle, for drawing frames of up to ``width`` x ``height``
    pixels offscreen."""
    spec = tunnel_spec()
    spec.visual.global_.offwidth = max(int(width), spec.visual.global_.offwidth)
    spec.visual.global_.offheight = max(int(height), spec.visual.global_.offheight)
    return spec.compile()


def physics_spec(num_vehicles: int) -> mujoco.MjSpec:
    """The physics of ``num_vehicles`` vehicles: the asset's options, the template vehicle's
    free body and inertia ``num_vehicles`` times (body ``i + 1`` is vehicle ``i``; names after
    the first suffixed ``_i``), nothing visual."""
    if not (isinstance(num_vehicles, int) and num_vehicles >= 1):
        raise ValueError(f"num_vehicles must be an integer >= 1, got {num_vehicles!r}")
    spec = tunnel_spec()
    template = spec.body(VEHICLE_BODY)
    for body in [b for b in spec.bodies if b.name not in ("world", VEHICLE_BODY)]:
        if body.parent.name in ("world", VEHICLE_BODY):  # the wings, the tail, the set-point marker
            spec.delete(body)
    for element in (*spec.geoms, *spec.cameras, *spec.lights, *spec.materials, *spec.textures):
        spec.delete(element)
    joint = template.first_joint()
    for i in range(1, num_vehicles):
        body = spec.worldbody.add_body(
            name=f"{VEHICLE_BODY}_{i}",
            pos=template.pos,
            mass=template.mass,
            ipos=template.ipos,
            inertia=template.inertia,
            explicitinertial=True,
        )
        body.add_freejoint(name=f"{joint.name}_{i}")
    return spec


def physics_model(num_vehicles: int) -> mujoco.MjModel:
    """:func:`physics_spec` compiled."""
    return physics_spec(num_vehicles).compile()


# the render model's moving parts, posed from the plant's state
WING_JOINTS = ("wing_upper_starboard", "wing_lower_starboard", "wing_upper_port", "wing_lower_port")
# per wing: the sign of its hinge angle that opens it away from the fuselage's X plane
_WING_SIGNS = (-1.0, 1.0, 1.0, -1.0)
WING_DIHEDRAL_RAD = math.radians(12.0)
WING_STROKE_RAD = math.radians(22.0)


def pose_scene(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: np.ndarray,
    flap_phase_rad: float,
    elevator_rad: float,
    rudder_rad: float,
    set_point_world_m: np.ndarray,
) -> None:
    """Pose the render model: the vehicle's free joint ``qpos`` (7, MuJoCo world) from the
    physics, the four wings opened by ``WING_DIHEDRAL_RAD + WING_STROKE_RAD (1 - cos phase) /
    2`` (upper and lower pairs clap together at phase 0, the clap-and-peel X), the elevator and
    rudder deflections, and the set-point marker at ``set_point_world_m`` (MuJoCo world);
    then the kinematics (``mj_forward``)."""
    data.qpos[:7] = qpos
    opening = WING_DIHEDRAL_RAD + WING_STROKE_RAD * 0.5 * (1.0 - math.cos(flap_phase_rad))
    for name, sign in zip(WING_JOINTS, _WING_SIGNS, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = sign * opening
    data.qpos[model.joint("elevator").qposadr[0]] = -elevator_rad  # trailing edge up: nose up
    data.qpos[model.joint("rudder").qposadr[0]] = rudder_rad
    data.mocap_pos[model.body("set_point").mocapid[0]] = set_point_world_m
    mujoco.mj_forward(model, data)
