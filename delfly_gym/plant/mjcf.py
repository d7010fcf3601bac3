"""The MuJoCo models of the tunnel, built from the shipped MJCF asset with ``mujoco.MjSpec``.

Two models: the *physics* model steps a batch of vehicles and holds nothing but what the
dynamics need (one free body per vehicle with the template's inertia; no geometry, cameras or
lights: the vehicles touch nothing, the aerodynamics are applied as wrenches, and every geom
costs ``mj_step`` its pose at every substep); the *render* model is the whole asset with one
vehicle (wings, tail, markers, the nozzle, the PIV sheet, the cameras), posed from a vehicle
of the physics model when a frame is drawn.
"""

from __future__ import annotations

from importlib import resources

import mujoco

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
    for element in (*spec.geoms, *spec.cameras, *spec.lights, *spec.materials, *spec.textures):
        spec.delete(element)
    template = spec.body(VEHICLE_BODY)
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
