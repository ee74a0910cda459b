"""The models layer's command: ``mrsolve convert``."""

from __future__ import annotations

import argparse

from .commandline import add_flags, input_folder, output_folder

__all__ = ["register"]


def _convert(a: argparse.Namespace) -> int:
    from .convert import convert

    out = output_folder(a.out)
    geometry = tuple(
        input_folder("--geometry", p, "a folder to search for mesh files") for p in a.geometry
    )
    c = convert(
        a.model,
        out,
        geometry_dirs=geometry,
        ignore_unsupported=a.ignore_unsupported,
    )
    print(f"wrote {c.urdf}")
    print(f"wrote {c.muscles}")
    print(f"wrote {len(c.meshes)} meshes in {c.urdf.parent / 'meshes'}")
    if c.missing_meshes:
        print(f"{len(c.missing_meshes)} mesh files not found (no visual for them)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("convert", help="convert an .osim model to URDF + muscle file + meshes")
    p.add_argument("model", help="OpenSim model (.osim)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--geometry", action="append", default=[], help="extra folder to search for meshes"
    )
    add_flags(p)
    p.set_defaults(run=_convert)
