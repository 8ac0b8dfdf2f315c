"""Command-line face of the planner: ``grasp-planner demo``.

Like the HTTP layer, it only converts arguments to planner calls and results to text.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from planner import nth_finger
from planner.objects import torus1225

#: built-in demo: three fingertips on the torus (vertex indices of torus1225)
DEMO_CONTACTS = (0, 400, 800)


def _demo(args: argparse.Namespace) -> int:
    mesh = torus1225()
    vertices = np.asarray(mesh.vertices)
    normals = np.asarray(mesh.vertex_normals)
    idx = list(DEMO_CONTACTS)
    result = nth_finger(
        vertices[idx],
        normals[idx],
        vertices,
        normals,
        friction=args.friction,
        cone_edges=args.cone_edges,
        center=np.asarray(mesh.center_mass),
        method=args.method,
    )
    order = np.argsort(-result.margin, kind="stable")[: args.top]
    print(f"torus1225: {len(vertices)} vertex candidates, fixed contacts at vertices {idx}")
    print(f"fixed contacts already force closure: {result.fixed_force_closure}")
    print(
        f"feasible: {int(result.feasible.sum())} ({result.method}, {result.n_bases} bases, "
        f"{result.n_facets} facets, torque scale {result.torque_scale:.4f} m, "
        f"{result.timings_ms['total']:.1f} ms)"
    )
    print(f"{'rank':>4} {'vertex':>6} {'x':>8} {'y':>8} {'z':>8} {'margin':>9}")
    for rank, i in enumerate(order, 1):
        if not result.feasible[i]:
            break
        x, y, z = vertices[i]
        print(f"{rank:>4} {i:>6} {x:8.4f} {y:8.4f} {z:8.4f} {result.margin[i]:9.5f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``grasp-planner`` console script."""
    parser = argparse.ArgumentParser(prog="grasp-planner", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run on the built-in torus with built-in contacts")
    demo.add_argument("--friction", type=float, default=0.5)
    demo.add_argument("--cone-edges", type=int, default=8)
    demo.add_argument("--method", choices=["exact", "sufficient"], default="exact")
    demo.add_argument("--top", type=int, default=10)
    demo.set_defaults(func=_demo)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
