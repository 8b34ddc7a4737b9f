#!/usr/bin/env python3
"""Writes config/teach/*.toml: the scripted guiding-hand paths the shipped demos were taught with.

Each path starts at the TCP pose of the ready posture, holds 0.5 s, then moves with a
minimum-jerk profile (position and rotation angle) to the demo's end pose, holds 0.5 s.
Run from the repository root:  python3 tools/teach_paths.py
"""
import math

START_P = (0.306891, 0.0, 0.486882)   # TCP at the ready posture (graspd model --q ready)
START_Q = (1.0, 0.0, 0.0, 0.0)         # (x, y, z, w): TCP z axis pointing down


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def axis_angle(axis, angle):
    n = math.sqrt(sum(c * c for c in axis))
    s = math.sin(angle / 2) / n
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2))


def min_jerk(s):
    return 10 * s**3 - 15 * s**4 + 6 * s**5


DEMOS = {
    # Orange, approached from the top: descend 8 cm while turning the hand 45° about the vertical.
    "orange_pick": dict(move=(0.0, 0.0, -0.08), axis=(0, 0, 1), angle=math.radians(45), T=2.5,
                        note="orange pick: from the top, descend 8 cm, turn 45 deg about the vertical"),
    # Orange place: lift 5 cm and tilt the hand 30° about the base y axis (roll it into the bowl).
    "orange_place": dict(move=(0.03, 0.0, 0.05), axis=(0, 1, 0), angle=math.radians(30), T=2.5,
                         note="orange place: lift 5 cm, tilt 30 deg about base y"),
    # Bottle, approached from the side: turn the hand from pointing down to pointing along +y.
    "bottle_pick": dict(move=(0.0, 0.20, -0.12), axis=(1, 0, 0), angle=math.radians(90), T=3.0,
                        note="bottle pick: from the side, hand turned 90 deg about base x to point along +y, moved 20 cm along +y and 12 cm down"),
    # Bottle place: turn 60° about the vertical towards the place location, lift 3 cm.
    "bottle_place": dict(move=(0.0, 0.05, 0.03), axis=(0, 0, 1), angle=math.radians(-60), T=2.5,
                         note="bottle place: turn 60 deg about the vertical, lift 3 cm"),
}

for name, d in DEMOS.items():
    rows = []
    hold = 0.5
    steps = 20
    rows.append((0.0, START_P, START_Q))
    for k in range(steps + 1):
        s = k / steps
        a = min_jerk(s)
        p = tuple(START_P[i] + a * d["move"][i] for i in range(3))
        q = qmul(axis_angle(d["axis"], a * d["angle"]), START_Q)
        rows.append((hold + s * d["T"], p, q))
    with open(f"config/teach/{name}.toml", "w") as f:
        f.write(f"# Teach-mode config of the shipped demo models/demos/{name}.csv ({d['note']}).\n")
        f.write("# Written by tools/teach_paths.py. Used as:\n")
        f.write(f"#   graspd teach --config config/teach/{name}.toml --out models/demos/{name}.csv\n\n")
        f.write("[robot]\nbackend = \"sim\"\nframe = \"tcp\"\n\n")
        f.write("[sim]\nseed = 1\npacing = \"virtual\"\n\n")
        f.write("[teach]\n# Compliant arm: no stiffness, light damping, weak null-space posture.\n")
        f.write("translational_stiffness = 0.0\nrotational_stiffness = 0.0\n")
        f.write("translational_damping = 10.0\nrotational_damping = 1.0\nnullspace_stiffness = 2.0\n\n")
        f.write("[teach.sim_hand]\n# The simulated person's grip on the TCP (spring-damper) and the path it walks.\n")
        f.write("stiffness = 400.0\nrotational_stiffness = 30.0\ndamping = 30.0\nrotational_damping = 2.0\n")
        f.write("# [t, x, y, z, qx, qy, qz, qw]\nwaypoints = [\n")
        for t, p, q in rows:
            f.write("    [" + ", ".join(f"{v:.6f}" for v in (t, *p, *q)) + "],\n")
        f.write("]\n")
    print("wrote", name)
