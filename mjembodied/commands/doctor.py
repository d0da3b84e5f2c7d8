"""Check that headless MuJoCo rendering works and describe the stack.

Renders a small textured scene off-screen and prints the GL backend in use (MUJOCO_GL),
the GL vendor / renderer / version strings, whether rendering is hardware-accelerated, and
the versions of mujoco, dm-control, torch and numpy. Exit code 1 if rendering fails.
"""

from __future__ import annotations

import json

NAME = "doctor"
HELP = "check headless rendering and print the rendering stack"


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--out", help="also write the report to this folder as doctor.json")


def run(args) -> int:
    from ..render.diagnostics import report
    from ..io import write_json

    info = report()
    if args.out:
        write_json(f"{args.out}/doctor.json", info)
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        gl = info.get("gl", {})
        print(f"backend (MUJOCO_GL):   {info['backend']}")
        for key in ("vendor", "renderer", "version"):
            print(f"GL {key + ':':<20}{gl.get(key, '?')}")
        if "hardware_accelerated" in info:
            print(f"hardware accelerated:  {'yes' if info['hardware_accelerated'] else 'no (software rasteriser)'}")
        for pkg, ver in info["versions"].items():
            print(f"{pkg + ':':<23}{ver}")
        if info["ok"]:
            print(f"rendering:             OK ({info['test_render_ms']} ms for a 64x64 test frame)")
        else:
            print(f"rendering:             FAILED - {info['error']}")
    return 0 if info["ok"] else 1
