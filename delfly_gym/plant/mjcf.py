"""The MuJoCo model of the tunnel with a batch of vehicles, from the shipped MJCF asset."""

from __future__ import annotations

import re
from importlib import resources


def build_mjcf(num_vehicles: int) -> str:
    """The tunnel MJCF with ``num_vehicles`` copies of the vehicle (names suffixed ``_i`` beyond
    the first)."""
    text = resources.files("delfly_gym").joinpath("assets/delfly_tunnel.xml").read_text()
    m = re.search(r"<!-- vehicle:begin -->(.*)<!-- vehicle:end -->", text, re.S)
    if m is None:  # pragma: no cover - the shipped asset has the markers
        raise RuntimeError("vehicle markers missing from the MJCF asset")
    block = m.group(1)
    copies = [block] + [re.sub(r'name="([^"]+)"', rf'name="\1_{i}"', block) for i in range(1, num_vehicles)]
    return text[: m.start(1)] + "".join(copies) + text[m.end(1) :]
