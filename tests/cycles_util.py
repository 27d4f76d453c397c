"""Cycles' own passes of a .blend, for the tests: the add-on's peer module
(vwspd_addon/cycles_peer.py) at a square resolution."""
from vwspd_addon.cycles_peer import read_parts, render  # noqa: F401


def render_cycles(blend: str, folder: str, res: int, spp: int,
                  passes=("Diffuse Indirect", "Diffuse Direct")) -> dict:
    return render(blend, folder, res, res, spp, passes=passes, timeout=1800)[0]
