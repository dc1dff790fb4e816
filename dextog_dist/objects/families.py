"""The five procedural families, one per DexTOG task.

Each generator draws at least eight shape parameters from its seed, within ranges of real
products (millimetres, written beside each family), and builds convex pieces with choices that
change the form, not only the scale (rounded-square or elliptic bodies, hexagonal pens, ribbed
or smooth caps, tapered or blunt stapler noses, straight or angled triggers).
"""

from __future__ import annotations

import numpy as np

from dextog_dist.objects import shapes
from dextog_dist.objects.blueprint import BASE, Blueprint, JointDef, ParamSpace, Piece, PointLabel, SurfaceLabel

MM = 1e-3

# ---------------------------------------------------------------------------------------- stapler
# Desk staplers (full-strip, e.g. 20-sheet models): 120-180 mm long, 30-45 mm wide, closed
# height 45-70 mm; the top arm opens 4-10 degrees at rest and closes onto the base when pressed.
STAPLER = ParamSpace({
    "base_length": (120, 180), "base_width": (30, 45), "base_height": (10, 20),
    "arm_length_ratio": (0.85, 0.98),  # arm length / base length
    "arm_width_ratio": (0.75, 0.95), "arm_thickness": (18, 30),
    "gap": (4, 12),  # height of the arm's underside above the base at the hinge
    "rest_angle_deg": (4, 10), "nose_taper": (0.35, 1.0),  # front height / back height of the arm
    "hinge_inset": (8, 20),  # hinge distance from the back of the base
}, {"base_profile": ("flat", "ramped")})


def stapler(seed: int) -> Blueprint:
    p = STAPLER.sample(seed, "stapler")
    L, W, H = p["base_length"] * MM, p["base_width"] * MM, p["base_height"] * MM
    La, Wa, T = L * p["arm_length_ratio"], W * p["arm_width_ratio"], p["arm_thickness"] * MM
    gap, inset = p["gap"] * MM, p["hinge_inset"] * MM
    x_back = -L / 2
    # Base: a plate, optionally ramped down at the front (a side profile extruded across y).
    front_h = H if p["base_profile"] == "flat" else 0.6 * H
    base_profile = np.array([[x_back, 0], [L / 2, 0], [L / 2, front_h], [x_back, H]])
    base = [Piece("base", shapes.extrude_y(base_profile, -W / 2, W / 2)),
            Piece("hinge_post", shapes.box((inset * 1.6, W * 0.5, gap + T * 0.5),
                                           (x_back + inset * 0.8, 0, H + (gap + T * 0.5) / 2)))]
    # Arm in its link frame: origin at the hinge axis, arm extending along +x, rotated up by
    # the rest angle so that q = rest angle closes it (positive q = pressing down).
    hinge = (x_back + inset, 0.0, H + gap + T / 2)
    a = np.deg2rad(p["rest_angle_deg"])
    R = shapes.rot_y(-a)  # nose up at rest
    xs = -inset * 0.6
    arm_profile = np.array([[xs, -T / 2], [La - inset, -T / 2], [La - inset, -T / 2 + T * p["nose_taper"]],
                            [xs, T / 2]])
    arm = shapes.extrude_y(arm_profile, -Wa / 2, Wa / 2)
    arm.apply_transform(_rot4(R))
    links = {BASE: base, "arm": [Piece("arm", arm)]}
    upright = Blueprint(
        "stapler", seed, p, links,
        JointDef("revolute", "arm", hinge, (0.0, 1.0, 0.0), upper=a, q_one=a, stiffness=0.2),
        surfaces=[SurfaceLabel("top_surface", "arm", "arm", (0.0, 0.0, 1.0), 0.7),
                  SurfaceLabel("bottom_surface", BASE, "base", (0.0, 0.0, -1.0), 0.9)])
    # Placed on its side (its -y face on the ground, the hinge axis vertical): upright, the
    # bottom surface lies on the table and no grasp from above can put a finger on it, so the
    # paper's clicking rule (thumb on the top, index or middle on the bottom) could never pass
    # (docs/experiments/code-rules-tasks.md#e-stapler-side). The paper places its staplers
    # "randomly on the ground"; on its side is one of a stapler's stable rests, the one this
    # task needs.
    return upright.placed(ON_SIDE)


# A quarter turn about x: +y goes up, +z (the stapler's top) faces -y.
ON_SIDE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


# ------------------------------------------------------------------------------------ spray_press
# Pump sprayers (perfume, nasal, fine-mist and lotion bottles): body diameter 30-75 mm, body
# height 70-170 mm (overall 100-240 mm with the pump), neck 16-30 mm wide, actuator 16-30 mm
# wide, pump stroke 4-10 mm.
SPRAY_PRESS = ParamSpace({
    "body_radius": (15, 37), "body_height": (70, 170), "shoulder_height": (5, 25),
    "neck_radius": (8, 15), "neck_height": (6, 18), "head_radius": (8, 15), "head_height": (12, 25),
    "stroke": (4, 10), "nozzle_length": (3, 10), "body_squash": (0.6, 1.0),
}, {"body_sides": (6, 8, 40)})


def spray_press(seed: int) -> Blueprint:
    p = SPRAY_PRESS.sample(seed, "spray_press")
    rb, hb, hs = p["body_radius"] * MM, p["body_height"] * MM, p["shoulder_height"] * MM
    rn, hn = p["neck_radius"] * MM, p["neck_height"] * MM
    rh, hh, stroke = min(p["head_radius"] * MM, rb * 0.9), p["head_height"] * MM, p["stroke"] * MM
    sq, sides = p["body_squash"], int(p["body_sides"])
    z_sh, z_neck = hb, hb + hs
    base = [Piece("body", shapes.frustum(rb, rb, 0.0, hb, sides, squash=sq)),
            Piece("shoulder", shapes.frustum(rb, rn * 1.05, z_sh, z_neck, sides, squash=sq)),
            Piece("neck", shapes.cylinder(rn, z_neck, z_neck + hn, 32)),
            Piece("stem_guide", shapes.cylinder(rn * 0.45, z_neck + hn, z_neck + hn + stroke + 2 * MM, 16))]
    z_head = z_neck + hn + stroke + 2 * MM  # the head sits above the stem by one stroke
    nozzle = p["nozzle_length"] * MM
    head = [Piece("head", shapes.cylinder(rh, 0.0, hh, 32)),
            Piece("nozzle", shapes.box((nozzle, 3.5 * MM, 3.5 * MM), (rh + nozzle / 2 - 1 * MM, 0, hh * 0.6)))]
    return Blueprint(
        "spray_press", seed, p, {BASE: base, "head": head},
        JointDef("prismatic", "head", (0.0, 0.0, z_head), (0.0, 0.0, -1.0), upper=stroke, q_one=stroke,
                 stiffness=20.0),
        surfaces=[SurfaceLabel("button_top_surface", "head", "head", (0.0, 0.0, 1.0), 0.9)])


# ---------------------------------------------------------------------------------- spray_trigger
# Trigger sprayers (household cleaners, 0.5-1 l): body 60-110 mm wide, 130-200 mm tall, overall
# 220-320 mm with the sprayer; the shroud 55-95 mm long, 25-45 mm tall; trigger 30-55 mm long,
# travel 10-22 degrees.
SPRAY_TRIGGER = ParamSpace({
    "body_width": (60, 110), "body_depth": (40, 70), "body_height": (130, 200), "corner": (8, 25),
    "neck_radius": (12, 18), "neck_height": (15, 30), "shroud_length": (55, 95), "shroud_height": (25, 45),
    "shroud_width": (22, 36), "trigger_length": (30, 55), "trigger_width": (12, 20),
    "trigger_thickness": (4, 8), "trigger_hang_deg": (0, 20), "travel_deg": (10, 22),
}, {"trigger_shape": ("straight", "angled")})


def spray_trigger(seed: int) -> Blueprint:
    p = SPRAY_TRIGGER.sample(seed, "spray_trigger")
    bw, bd, bh = p["body_width"] * MM, p["body_depth"] * MM, p["body_height"] * MM
    rn, hn = p["neck_radius"] * MM, p["neck_height"] * MM
    sh, sw = p["shroud_height"] * MM, p["shroud_width"] * MM
    tl, tw, tt = p["trigger_length"] * MM, p["trigger_width"] * MM, p["trigger_thickness"] * MM
    hang, travel = np.deg2rad(p["trigger_hang_deg"]), np.deg2rad(p["travel_deg"])
    # The pump housing rises above the collar far enough that the hanging trigger clears the
    # bottle, and the hinge sits far enough forward that a full pull clears the housing.
    r_pump = 0.8 * rn
    riser = tl * np.cos(hang) + 4 * MM
    z_collar, z_shroud = bh + hn, bh + hn + riser
    hinge_x = r_pump + tt + tl * np.sin(travel) + 4 * MM
    sl = max(p["shroud_length"] * MM, hinge_x + rn + 10 * MM)
    base = [Piece("body", shapes.prism(shapes.rounded_rect(bw, bd, p["corner"] * MM), 0.0, bh)),
            Piece("neck", shapes.cylinder(rn, bh, z_collar, 32)),
            Piece("pump", shapes.cylinder(r_pump, z_collar, z_shroud, 32)),
            # The shroud overhangs the front (+x); the trigger hangs below its front part.
            Piece("shroud", shapes.box((sl, sw, sh), (sl / 2 - rn, 0, z_shroud + sh / 2))),
            Piece("nozzle", shapes.box((8 * MM, 8 * MM, 8 * MM), (sl - rn + 4 * MM, 0, z_shroud + sh * 0.6)))]
    # Trigger in its link frame (origin at the hinge): hanging down and a little forward; its
    # front face (+x) is where the finger pulls; pulling turns it towards the bottle: +q about +y.
    upper_len = tl if p["trigger_shape"] == "straight" else tl * 0.6
    seg = shapes.box((tt, tw, upper_len), (0, 0, -upper_len / 2))
    seg.apply_transform(_rot4(shapes.rot_y(-hang)))
    pieces = [Piece("trigger", seg)]
    if p["trigger_shape"] == "angled":  # a lower segment bent further forward, a finger rest
        lower_len = tl - upper_len
        knee = np.array([np.sin(hang), 0.0, -np.cos(hang)]) * upper_len
        low = shapes.box((tt, tw, lower_len), (0, 0, -lower_len / 2))
        low.apply_transform(_rot4(shapes.rot_y(-hang - np.deg2rad(25))))
        low.apply_translation(knee)
        pieces.append(Piece("trigger", low))
    return Blueprint(
        "spray_trigger", seed, p, {BASE: base, "trigger": pieces},
        JointDef("revolute", "trigger", (hinge_x, 0.0, z_shroud), (0.0, 1.0, 0.0), upper=travel, q_one=travel,
                 stiffness=0.3),
        surfaces=[SurfaceLabel("trigger_outer_surface", "trigger", "trigger", (1.0, 0.0, 0.0), 0.6)])


# ----------------------------------------------------------------------------------------- bottle
# Screw-cap bottles (water, juice, sauce): body diameter 50-90 mm, height 100-250 mm, neck
# 20-40 mm wide, cap 24-48 mm wide and 12-30 mm tall; the cap turns several turns to open.
BOTTLE = ParamSpace({
    "body_radius": (25, 45), "body_height": (90, 220), "shoulder_height": (15, 50),
    "neck_radius": (10, 19), "neck_height": (5, 25), "cap_extra_radius": (1, 5), "cap_height": (12, 30),
    "waist_depth": (0, 6), "body_squash": (0.75, 1.0),
}, {"cap_sides": (12, 24, 48), "shoulder_steps": (1, 2, 3)})
CAP_TURNS = 3  # joint range: three full turns
CAP_Q_ONE = np.pi  # half a turn counts as theta = 1 (success at theta > 0.6: about 108 degrees)


def bottle(seed: int) -> Blueprint:
    p = BOTTLE.sample(seed, "bottle")
    rb, hb, hs = p["body_radius"] * MM, p["body_height"] * MM, p["shoulder_height"] * MM
    rn, hn = p["neck_radius"] * MM, p["neck_height"] * MM
    rc, hc, sq = rn + p["cap_extra_radius"] * MM, p["cap_height"] * MM, p["body_squash"]
    waist = p["waist_depth"] * MM
    # Body: lower and upper sections with an optional waist (grip) between them.
    zw = hb * 0.55
    base = [Piece("body", shapes.frustum(rb, rb - waist, 0.0, zw, 48, squash=sq)),
            Piece("body", shapes.frustum(rb - waist, rb, zw, hb, 48, squash=sq))]
    steps = int(p["shoulder_steps"])
    z = hb
    for k in range(steps):  # 1-3 conical steps: a cone, or an approximate dome
        f0, f1 = k / steps, (k + 1) / steps
        r0, r1, z1 = _shoulder_radius(rb, rn, f0, steps), _shoulder_radius(rb, rn, f1, steps), hb + hs * f1
        s0, s1 = sq + (1 - sq) * f0, sq + (1 - sq) * f1  # elliptic body to round neck
        base.append(Piece("shoulder", shapes.hull(np.concatenate(
            (shapes.ring(r0, r0 * s0, z, 48), shapes.ring(r1, r1 * s1, z1, 48))))))
        z = z1
    base.append(Piece("neck", shapes.cylinder(rn, z, z + hn, 32)))
    z_cap = z + hn
    cap = [Piece("cap", shapes.cylinder(rc, 0.0, hc, int(p["cap_sides"])))]
    return Blueprint(
        "bottle", seed, p, {BASE: base, "cap": cap},
        JointDef("revolute", "cap", (0.0, 0.0, z_cap), (0.0, 0.0, 1.0), upper=CAP_TURNS * 2 * np.pi,
                 q_one=CAP_Q_ONE, damping=0.01),
        surfaces=[SurfaceLabel("cap_surface", "cap", "cap", None)],
        points=[PointLabel("cap_centre", "cap", (0.0, 0.0, hc / 2))])


# -------------------------------------------------------------------------------------------- pen
# Retractable ballpoint pens: 115-165 mm long, barrel 8-14 mm across, push button 4-8 mm wide
# protruding 5-10 mm, stroke 2-5 mm; round or hexagonal barrels, with a pocket clip.
PEN = ParamSpace({
    "barrel_radius": (4, 7), "barrel_length": (85, 110), "grip_length": (15, 30), "grip_extra": (0, 1.5),
    "tip_length": (8, 15), "button_radius": (2, 4), "button_length": (5, 10), "stroke": (2, 5),
    "clip_length": (30, 50), "clip_width": (3, 6),
}, {"barrel_sides": (6, 32), "grip_sides": (32,)})


def pen(seed: int) -> Blueprint:
    """Built along +x lying on the ground (z = barrel radius), button at +x."""
    p = PEN.sample(seed, "pen")
    rb, lb, lg = p["barrel_radius"] * MM, p["barrel_length"] * MM, p["grip_length"] * MM
    rg, lt = rb + p["grip_extra"] * MM, p["tip_length"] * MM
    rbtn, lbtn, stroke = min(p["button_radius"] * MM, rb * 0.8), p["button_length"] * MM, p["stroke"] * MM
    sides = int(p["barrel_sides"])
    R_long = _rot4(shapes.rot_y(np.pi / 2))  # local z (piece axis) -> base +x
    x0 = -(lt + lg + lb) / 2  # tip end

    def along_x(mesh, x_start):
        mesh.apply_transform(R_long)
        mesh.apply_translation((x_start, 0.0, rg))
        return mesh

    base = [Piece("tip", along_x(shapes.frustum(rb * 0.25, rg * 0.95, 0.0, lt, 32), x0)),
            Piece("grip", along_x(shapes.cylinder(rg, 0.0, lg, 32), x0 + lt)),
            Piece("barrel", along_x(shapes.cylinder(rb, 0.0, lb, sides), x0 + lt + lg))]
    cl, cw = p["clip_length"] * MM, p["clip_width"] * MM
    x_end = x0 + lt + lg + lb
    base.append(Piece("clip", shapes.box((cl, cw, 2.5 * MM), (x_end - cl / 2 - 3 * MM, 0, rg + rb + 1.0 * MM))))
    # Button link origin at the barrel end; the button sticks out along +x and presses in (-x).
    btn = shapes.cylinder(rbtn, 0.0, lbtn, 24)
    btn.apply_transform(R_long)
    return Blueprint(
        "pen", seed, p, {BASE: base, "button": [Piece("button", btn)]},
        JointDef("prismatic", "button", (x_end, 0.0, rg), (-1.0, 0.0, 0.0), upper=stroke, q_one=stroke,
                 stiffness=5.0),
        surfaces=[SurfaceLabel("button_top_surface", "button", "button", (1.0, 0.0, 0.0), 0.9)],
        mass_kg=0.1)


def _rot4(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    return T


# Overall extents at rest (x, y, z) in millimetres that every generated object must respect:
# the envelope of the real products named above each family.
OVERALL_MM = {  # x, y, z extents as placed (the stapler lies on its side: its height is along y)
    "stapler": ((120, 180), (35, 75), (30, 45)),
    "spray_press": ((30, 75), (20, 75), (100, 240)),
    "spray_trigger": ((80, 140), (40, 70), (220, 320)),
    "bottle": ((50, 90), (40, 90), (150, 300)),
    "pen": ((110, 170), (8, 16), (8, 18)),
}

FAMILIES = {
    "stapler": stapler,
    "spray_press": spray_press,
    "spray_trigger": spray_trigger,
    "bottle": bottle,
    "pen": pen,
}
PARAM_SPACES = {"stapler": STAPLER, "spray_press": SPRAY_PRESS, "spray_trigger": SPRAY_TRIGGER,
                "bottle": BOTTLE, "pen": PEN}


def blueprint(family: str, seed: int) -> Blueprint:
    if family not in FAMILIES:
        raise ValueError(f"unknown object family {family!r}; families: {sorted(FAMILIES)}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return FAMILIES[family](seed)


def _shoulder_radius(rb: float, rn: float, f: float, steps: int) -> float:
    """Shoulder radius at height fraction f: a straight cone for one step, a dome otherwise."""
    return rn + (rb - rn) * ((1 - f) if steps == 1 else np.cos(0.5 * np.pi * f))
