"""Mesh builders for GRAB's 51 objects: closed solids made of primitives, sizes in metres.

Every builder returns a `manifold3d.Manifold` (a closed, oriented solid; unions and differences
of parts stay watertight) in its *design frame*: +Y up, the object resting on y = 0 and roughly
centred on x = z = 0. `service.objects.solids.finish` turns a solid into the ~300-vertex trimesh
the library ships and moves it so that its base is exactly centred on the origin (the offset it
applies is returned, so that grasp sites and points written in the design frame can follow).
The primitives, and the basic shapes (cube, sphere, cylinder, pyramid, torus; re-exported here),
are in service/objects/solids.py.

Orientation (project convention, see `service.objects.library`): the user stands at +Z facing
-Z, so the user's right is +X and their left -X. Handles point +X; the side a user drinks from,
looks at or looks through faces +Z; elongated things lie flat along X with the held end at +X
and the working end (blade, head, bristles, beam, nozzle) at -X; figurines face +Z.
"""

from __future__ import annotations

import manifold3d as mf
import numpy as np

from service.objects.solids import (  # noqa: F401 (the basic shapes are re-exported: library objects too)
    Solid,
    ball,
    box,
    cube,
    cylinder,
    ellipsoid,
    floor_cut,
    hull,
    lathe,
    n_segments,
    pyramid,
    ring,
    rod,
    rounded_box,
    slab,
    sphere,
    torus,
    tube,
    union,
)

# ---- Vessels -------------------------------------------------------------------------------------

def mug(height: float = 0.095, radius: float = 0.04, wall: float = 0.006) -> Solid:
    """A straight mug with a C handle on +X.

        ________
       |  ____  |__
       | |    | |  \\
       | |    | |  |   <- handle, in the XY plane
       | |____| |__/
       |________|
    """
    body = lathe([(radius, 0), (radius, height)])
    cavity = lathe([(radius - wall, 0.008), (radius - wall, height + 0.01)])
    handle = ring(0.025, 0.0065, axis="z", segments=20, tube_segments=10, degrees=200)
    handle = handle.rotate([0, 0, -100]).scale([0.85, 1, 1]).translate([radius - 0.0015, 0.05, 0])
    return union(body, handle) - cavity


def cup(height: float = 0.10, top_radius: float = 0.04, bottom_radius: float = 0.031,
        wall: float = 0.004) -> Solid:
    """A handleless, slightly tapered drinking cup (a tumbler)."""
    return lathe([(bottom_radius, 0), (top_radius, height), (top_radius - wall, height),
                  (bottom_radius - wall, 0.007)])


def bowl(radius: float = 0.075, height: float = 0.065, foot_radius: float = 0.035,
         wall: float = 0.005) -> Solid:
    """A round bowl on a low foot ring: an elliptical wall rising to a vertical rim."""
    foot = 0.007
    t = np.linspace(0, np.pi / 2, 9)
    outer = [(foot_radius + (radius - foot_radius) * np.sin(a), height - (height - foot) * np.cos(a)) for a in t]
    inner_r = radius - wall
    inner = [(foot_radius + (inner_r - foot_radius) * np.sin(a), height - (height - foot - wall) * np.cos(a))
             for a in t[::-1]]
    return lathe([(foot_radius, 0), *outer, *inner[:-1]])


def wineglass() -> Solid:
    """A wine glass, 20 cm: a round foot, a thin stem and a hollow tulip bowl.

         \\    /       bowl (hollow), rim 7 cm, widest 8.6 cm
          \\__/
           ||         stem, 9 mm
          _||_
         /____\\      foot, 7.4 cm
    """
    outline = [
        (0.037, 0.0), (0.037, 0.003), (0.014, 0.006), (0.0045, 0.016),          # foot
        (0.0045, 0.088), (0.008, 0.097),                                          # stem
        (0.016, 0.101), (0.028, 0.108), (0.037, 0.119), (0.042, 0.134),           # bowl, outside
        (0.043, 0.150), (0.041, 0.168), (0.038, 0.186), (0.036, 0.200),
        (0.032, 0.200), (0.034, 0.186), (0.037, 0.168), (0.039, 0.150),           # bowl, inside
        (0.037, 0.134), (0.032, 0.121), (0.023, 0.112), (0.010, 0.107),
    ]
    return lathe(outline, segments=28)


def teapot() -> Solid:
    """A round teapot with a lid knob, a spout rising on -X and a loop handle on +X."""
    body = lathe([(0.05, 0.0), (0.062, 0.012), (0.069, 0.035), (0.069, 0.055), (0.063, 0.078),
                  (0.05, 0.095), (0.038, 0.103), (0.036, 0.108),                 # shoulder, lid seat
                  (0.03, 0.112), (0.016, 0.118), (0.007, 0.121),                  # lid
                  (0.007, 0.128), (0.012, 0.132), (0.009, 0.138), (0.001, 0.14)])  # knob
    spout = tube([(-0.05, 0.03, 0), (-0.088, 0.062, 0), (-0.118, 0.102, 0)], [0.014, 0.009, 0.0065])
    handle = tube([(0.045, 0.096, 0), (0.075, 0.104, 0), (0.098, 0.088, 0), (0.104, 0.062, 0),
                   (0.093, 0.036, 0), (0.062, 0.022, 0)], 0.007)
    return union(body, spout, handle)


def waterbottle(height: float = 0.215, radius: float = 0.035) -> Solid:
    """A plastic water bottle: a grip waist, a shoulder, a neck and a screw cap."""
    return lathe([(radius - 0.002, 0), (radius, 0.005), (radius, 0.06), (radius - 0.003, 0.075),
                  (radius, 0.09), (radius, 0.15), (0.030, 0.17), (0.019, 0.183), (0.013, 0.19),
                  (0.016, 0.191), (0.016, height - 0.002), (0.014, height)], segments=28)


def fryingpan() -> Solid:
    """A frying pan, 20 cm across, with a long handle along +X (37 cm overall)."""
    pan = lathe([(0.082, 0), (0.088, 0.004), (0.100, 0.045)])
    cavity = lathe([(0.082, 0.005), (0.095, 0.045), (0.12, 0.08)])
    handle = hull(ellipsoid((0.09, 0.034, 0), (0.012, 0.008, 0.012)),
                  ellipsoid((0.265, 0.052, 0), (0.012, 0.009, 0.017)))
    return union(pan, handle) - cavity


# ---- Tools and toiletries (lying flat, held end at +X, working end at -X) ------------------------

def knife() -> Solid:
    """A kitchen knife, 28 cm, lying flat: handle x in [-0.055, 0.055], blade towards -X with
    its edge facing -Z.

         spine
       _______________________ ______
      <_______________________|______|   (top view)
         edge (-Z)              handle
    """
    handle = hull(ellipsoid((-0.05, 0.009, 0), (0.007, 0.009, 0.012)),
                  ellipsoid((0.05, 0.009, 0), (0.008, 0.0085, 0.011)))
    blade = slab([(-0.045, 0.011), (-0.045, -0.020), (-0.15, -0.019), (-0.19, -0.013),
                  (-0.213, -0.004), (-0.225, 0.006), (-0.20, 0.011)], 0.0025)
    return union(handle, blade.translate([0, 0.009, 0]))


def hammer() -> Solid:
    """A claw hammer lying flat: handle along X ending at +X, head at -X, striking face -Z."""
    head_x, y = -0.13, 0.014
    face = rod((head_x, y, -0.05), (head_x, y, 0.005), 0.014, segments=16)
    claw = hull(box((head_x, y, 0.005), (0.022, 0.026, 0.004)),
                box((head_x, y + 0.006, 0.055), (0.018, 0.006, 0.004)))
    handle = hull(ellipsoid((head_x, y, 0), (0.012, 0.011, 0.013)),
                  ellipsoid((0.165, y - 0.002, 0), (0.012, 0.012, 0.015)))
    return union(face, claw, handle)


def toothbrush() -> Solid:
    """A toothbrush, 19 cm, lying flat: handle at +X, head with a bristle block (up) at -X."""
    y = 0.0045
    handle = union(hull(ellipsoid((0.09, y, 0), (0.006, 0.0045, 0.007)),
                        ellipsoid((0.02, y, 0), (0.01, 0.0045, 0.006))),
                   hull(ellipsoid((0.02, y, 0), (0.01, 0.0045, 0.006)),
                        ellipsoid((-0.055, y, 0), (0.006, 0.003, 0.0035))))
    head = hull(ellipsoid((-0.065, y, 0), (0.006, 0.0035, 0.006)),
                ellipsoid((-0.09, y, 0), (0.005, 0.0035, 0.0065)))
    bristles = rounded_box((-0.077, 0.0125, 0), (0.026, 0.011, 0.011), 0.0015)
    return union(handle, head, bristles)


def toothpaste() -> Solid:
    """A toothpaste tube, 19 cm, lying flat: a round shoulder and cap at -X, flattening to a
    crimped seal at +X."""
    y = 0.018
    def disc(x, r):
        return rod((x, y, 0), (x + 0.002, y, 0), r, segments=20)
    body = hull(disc(-0.06, 0.018), box((0.08, 0.0035, 0), (0.004, 0.004, 0.05)))
    shoulder = hull(disc(-0.06, 0.018), disc(-0.072, 0.010))
    cap = rod((-0.07, y, 0), (-0.095, y, 0), 0.011, segments=16)
    crimp = box((0.086, 0.0035, 0), (0.014, 0.003, 0.052))
    return union(body, shoulder, cap, crimp)


def flashlight() -> Solid:
    """A flashlight, 18 cm, lying flat: tail at +X, the wider head (beam) at -X, a switch on top."""
    r_head = 0.021
    barrel = lathe([(0.012, 0.09), (0.014, 0.087), (0.014, 0.06), (0.0135, 0.055), (0.0135, -0.035),
                    (0.021, -0.062), (0.021, -0.088), (0.019, -0.09)][::-1], axis="x", segments=24)
    button = rounded_box((-0.015, r_head + 0.0125, 0), (0.014, 0.006, 0.009), 0.002)
    return union(barrel.translate([0, r_head, 0]), button)


def doorknob() -> Solid:
    """A round door knob on its rose plate (as when unmounted: the rose on the table, knob up)."""
    return lathe([(0.03, 0), (0.03, 0.006), (0.026, 0.009), (0.011, 0.012), (0.009, 0.03),
                  (0.012, 0.036), (0.022, 0.045), (0.028, 0.058), (0.027, 0.07), (0.019, 0.08),
                  (0.008, 0.085)], segments=28)


def lightbulb() -> Solid:
    """A pear-shaped light bulb standing on its screw base, 11 cm."""
    screw = [(0.005, 0.0), (0.011, 0.003)]
    for i in range(4):  # thread ridges
        y = 0.005 + 0.0055 * i
        screw += [(0.0135, y), (0.0135, y + 0.002), (0.0122, y + 0.0035)]
    bulb_c, bulb_r = 0.076, 0.03
    angles = np.linspace(-np.pi / 2 + 0.5, np.pi / 2, 8)
    glass = [(bulb_r * np.cos(a), bulb_c + bulb_r * np.sin(a)) for a in angles]
    return lathe(screw + [(0.0135, 0.029), (0.016, 0.034), (0.02, 0.045)] + glass[:-1], segments=24)


def stamp() -> Solid:
    """A rubber stamp: a rectangular block with the rubber pad underneath and a turned knob."""
    pad = box((0, 0.0015, 0), (0.046, 0.003, 0.031))
    block = rounded_box((0, 0.014, 0), (0.05, 0.022, 0.035), 0.003)
    knob = lathe([(0.013, 0.024), (0.008, 0.034), (0.009, 0.045), (0.016, 0.062), (0.018, 0.072),
                  (0.014, 0.08), (0.005, 0.084)], segments=20)
    return union(pad, block, knob)


def stapler() -> Solid:
    """A desk stapler, 15 cm: base plate, hinge at +X, the arm's head (staple exit) at -X."""
    base = rounded_box((0, 0.005, 0), (0.15, 0.01, 0.038), 0.003)
    arm = hull(rounded_box((0.058, 0.026, 0), (0.032, 0.034, 0.034), 0.005),
               rounded_box((-0.058, 0.042, 0), (0.034, 0.024, 0.03), 0.005))
    return union(base, arm)


def scissors() -> Solid:
    """Scissors, 20 cm, lying flat and closed: finger rings at +X, blades pointing -X."""
    y = 0.004
    rings = union(ring(0.014, 0.004, segments=20, tube_segments=8).scale([1.2, 1, 1]).translate([0.06, y, 0.019]),
                  ring(0.012, 0.004, segments=20, tube_segments=8).scale([1.3, 1, 1]).translate([0.062, y, -0.018]))
    shanks = union(tube([(0.042, y, 0.012), (0.012, y, 0.003)], 0.0042, 10),
                   tube([(0.044, y, -0.011), (0.012, y, -0.003)], 0.0042, 10))
    lower = hull(box((0.01, 0.0025, -0.002), (0.02, 0.003, 0.012)), box((-0.125, 0.0025, 0.001), (0.002, 0.003, 0.002)))
    upper = hull(box((0.01, 0.0055, 0.002), (0.02, 0.003, 0.012)), box((-0.123, 0.0055, -0.001), (0.002, 0.003, 0.002)))
    pivot = rod((0, 0.0, 0), (0, 0.008, 0), 0.0045, segments=12)
    return union(rings, shanks, lower, upper, pivot)


# ---- Food ----------------------------------------------------------------------------------------

def apple() -> Solid:
    """An apple, 8.2 cm across: dimpled top and bottom and a short stem."""
    flesh = lathe([(0.008, 0.004), (0.016, 0.0015), (0.027, 0.006), (0.036, 0.017), (0.041, 0.033),
                   (0.041, 0.047), (0.037, 0.061), (0.028, 0.071), (0.016, 0.074), (0.007, 0.07),
                   (0.002, 0.066)], segments=28)
    stem = tube([(0, 0.064, 0), (0.002, 0.078, 0), (0.005, 0.086, 0)], 0.0022, 8)
    return union(flesh, stem)


def banana() -> Solid:
    """A banana, 20 cm along the curve, lying on its back with both ends up: the stem end at
    +X, the tip at -X."""
    bend, r0, half_angle = 0.12, 0.018, np.radians(48)
    angles = np.linspace(-half_angle, half_angle, 11)
    taper = np.sqrt(1 - (angles / half_angle) ** 4) * 0.85 + 0.15
    centres = [(bend * np.sin(a), r0 + bend * (1 - np.cos(a)), 0) for a in angles]
    body = tube(centres, r0 * taper, 14)
    end = angles[-1]
    stem_dir = np.array([np.cos(end), np.sin(end), 0])
    stem = tube([centres[-1], np.asarray(centres[-1]) + 0.028 * stem_dir], [0.005, 0.0045], 8)
    return union(body, stem)


# ---- Devices -------------------------------------------------------------------------------------

def phone() -> Solid:
    """A smartphone, 14.6 x 7.1 x 0.75 cm, lying screen up, speaker end at -Z."""
    w, t, l, corner = 0.071, 0.0075, 0.146, 0.009
    cx, cz = w / 2 - corner, l / 2 - corner
    tori = [ring(corner - t / 2, t / 2, segments=12, tube_segments=8).translate([sx * cx, t / 2, sz * cz])
            for sx in (-1, 1) for sz in (-1, 1)]
    return hull(*tori)


def camera() -> Solid:
    """A small system camera: body 13 x 8 x 5 cm, a lens on the far side (-Z), a prism hump,
    and the hand grip at the user's right (+X); the viewfinder faces the user (+Z)."""
    body = rounded_box((0, 0.04, 0), (0.13, 0.08, 0.05), 0.008)
    grip = rounded_box((0.048, 0.038, -0.028), (0.03, 0.072, 0.022), 0.008)
    hump = hull(box((-0.005, 0.081, 0.004), (0.05, 0.002, 0.036)), box((-0.005, 0.097, 0.01), (0.026, 0.004, 0.022)))
    lens = lathe([(0.03, 0.02), (0.032, -0.02), (0.03, -0.06), (0.027, -0.075)][::-1], axis="z", segments=24)
    viewfinder = rounded_box((-0.005, 0.088, 0.026), (0.022, 0.018, 0.01), 0.002)
    return union(body, grip, hump, lens.translate([-0.005, 0.042, 0]), viewfinder)


def binoculars() -> Solid:
    """Binoculars lying flat: two barrels along Z (objectives at -Z, eyepieces towards the user
    at +Z) joined by a hinge bridge with a focus wheel."""
    half_gap, r = 0.034, 0.024
    barrel = lathe([(0.023, -0.07), (0.024, -0.066), (0.024, 0.01), (0.018, 0.03), (0.016, 0.032),
                    (0.016, 0.058), (0.014, 0.062)], axis="z", segments=20)
    barrels = union(barrel.translate([-half_gap, r, 0]), barrel.translate([half_gap, r, 0]))
    bridge = union(rounded_box((0, r + 0.006, -0.005), (2 * half_gap, 0.012, 0.036), 0.005),
                   rod((0, r + 0.004, -0.03), (0, r + 0.004, 0.05), 0.01, segments=12),
                   rod((-0.009, r + 0.016, 0.03), (0.009, r + 0.016, 0.03), 0.009, segments=14))
    return union(barrels, bridge)


def mouse() -> Solid:
    """A computer mouse, 11 x 6 x 3.8 cm: buttons at -Z (away from the user), palm rest at +Z."""
    shell = hull(ellipsoid((0, 0.017, 0.018), (0.03, 0.023, 0.042)),
                 ellipsoid((0, 0.012, -0.028), (0.026, 0.014, 0.028)))
    wheel = rod((-0.003, 0.026, -0.03), (0.003, 0.026, -0.03), 0.0065, segments=14)
    return floor_cut(union(shell, wheel), 0.002)


def gamecontroller() -> Solid:
    """A game pad, 16 x 5 x 11 cm: a central body, two grips reaching back towards the user (+Z)
    and down to the table, two thumb sticks and four buttons."""
    body = hull(ellipsoid((-0.035, 0.028, -0.01), (0.03, 0.018, 0.032)),
                ellipsoid((0.035, 0.028, -0.01), (0.03, 0.018, 0.032)))
    grips = [hull(ellipsoid((s * 0.05, 0.026, 0.0), (0.028, 0.019, 0.03)),
                  ellipsoid((s * 0.062, 0.017, 0.045), (0.019, 0.017, 0.022))) for s in (-1, 1)]
    sticks = [rod((x, 0.04, z), (x, 0.052, z), 0.008, 0.009, 12) for x, z in ((-0.038, -0.012), (0.018, 0.012))]
    buttons = [ball((0.04 + dx, 0.045, -0.012 + dz), 0.005, 8)
               for dx, dz in ((0.011, 0), (-0.011, 0), (0, 0.011), (0, -0.011))]
    return union(body, *grips, *sticks, *buttons)


def alarmclock() -> Solid:
    r"""A twin-bell alarm clock, 13 cm: a round case (face towards the user, +Z) on two feet,
    two bells and a carrying loop on top, a setting key at the back.

        (\_/)      bells and loop
       ( 12  )     case with hands
        /   \      feet
    """
    case_y, case_r = 0.062, 0.05
    case = lathe([(case_r, -0.02), (case_r, 0.016), (0.044, 0.022)], axis="z", segments=32)
    hands = [box((0, 0.014, 0.022), (0.0035, 0.033, 0.003)), box((0.0115, 0, 0.0235), (0.025, 0.005, 0.0031))]
    clock = union(case, *hands).translate([0, case_y, 0])
    feet = [tube([(s * 0.028, 0.025, 0), (s * 0.036, 0.005, 0)], 0.0055, 8) for s in (-1, 1)]
    tilt, seat = 35.0, case_r - 0.007  # bells lean 35 degrees out, sunk 7 mm into the case
    dome = ellipsoid((0, 0, 0), (0.022, 0.022, 0.017), 16).trim_by_plane([0, 1, 0], 0.0)
    bells = [dome.rotate([0, 0, -s * tilt]).translate(
        [s * seat * np.sin(np.radians(tilt)), case_y + seat * np.cos(np.radians(tilt)), 0]) for s in (-1, 1)]
    loop = tube([(-0.012, case_y + 0.046, 0), (-0.008, case_y + 0.06, 0), (0.008, case_y + 0.06, 0),
                 (0.012, case_y + 0.046, 0)], 0.0035, 8)
    key = rod((0, case_y, -0.019), (0, case_y, -0.03), 0.008, segments=10)
    return union(clock, *feet, *bells, loop, key)


# ---- Wearables and the flute ---------------------------------------------------------------------

def eyeglasses() -> Solid:
    """Glasses standing open as put down on a table: lenses in the XY plane (front at -Z, the
    wearer's side +Z), left lens at -X, temples reaching back along +Z, tips bent down.

        ___     ___
       /   \\___/   \\      front view: rims with lenses, bridge
       \\___/   \\___/
    """
    lens_c, lens_y = 0.033, 0.02
    rim = ring(0.02, 0.0028, axis="z", segments=20, tube_segments=8).scale([1.22, 0.85, 1])
    lens = rod((0, 0, -0.001), (0, 0, 0.001), 0.02, segments=20).scale([1.22, 0.85, 1])
    rims = [union(rim, lens).translate([s * lens_c, lens_y, 0]) for s in (-1, 1)]
    bridge = tube([(-0.012, lens_y + 0.008, 0), (0, lens_y + 0.011, -0.002), (0.012, lens_y + 0.008, 0)], 0.0025, 8)
    temples = [tube([(s * 0.055, lens_y + 0.007, 0.0), (s * 0.062, lens_y + 0.009, 0.012),
                     (s * 0.064, lens_y + 0.009, 0.115), (s * 0.062, 0.0035, 0.14)], 0.0028, 8) for s in (-1, 1)]
    return union(*rims, bridge, *temples)


def headphones() -> Solid:
    """Over-ear headphones standing on their cups: cups at +-X facing each other (left cup at
    -X), the headband arching over the top."""
    cup_r, cup_x = 0.04, 0.075
    cups = [rod((s * (cup_x - 0.0125), cup_r, 0), (s * (cup_x + 0.0125), cup_r, 0), cup_r, cup_r * 0.85, 20)
            for s in (-1, 1)]
    band = mf.CrossSection.square([0.008, 0.03], True).translate([0.085, 0]).revolve(n_segments(20, 8), 180)
    band = band.translate([0, 2 * cup_r, 0])
    yokes = [rod((s * 0.085, 2 * cup_r + 0.002, 0), (s * 0.085, 2 * cup_r - 0.012, 0), 0.006, segments=10)
             for s in (-1, 1)]
    return union(*cups, band, *yokes)


def watch() -> Solid:
    """A wrist watch with its strap closed into a loop (axis along X, as round a forearm), the
    face on top."""
    loop_y = 0.029
    strap = mf.CrossSection.square([0.003, 0.02]).translate([0.026, -0.01]).revolve(n_segments(28, 8))
    strap = strap.rotate([0, 90, 0]).scale([1, 1.0, 1.15]).translate([0, loop_y, 0])
    case = lathe([(0.019, loop_y + 0.02), (0.02, loop_y + 0.03), (0.017, loop_y + 0.037)], segments=24)
    crown = rod((0.019, loop_y + 0.031, 0), (0.025, loop_y + 0.031, 0), 0.0025, segments=8)
    return union(strap, case, crown)


def flute() -> Solid:
    """A concert flute, 60 cm, lying flat along X: the head joint (crown, lip plate) at -X,
    the foot at +X, i.e. pointing to the player's right when played."""
    r, length = 0.0095, 0.6
    x0 = -length / 2
    outline = [(0.008, x0), (0.0105, x0 + 0.003), (0.0105, x0 + 0.012), (r, x0 + 0.014)]
    for x in (-0.1, 0.06, 0.22):  # joint rings
        outline += [(r, x - 0.008), (0.0108, x - 0.006), (0.0108, x + 0.006), (r, x + 0.008)]
    outline += [(r, length / 2 - 0.004), (0.0085, length / 2)]
    body = lathe(outline, axis="x", segments=14).translate([0, 0.0108, 0])
    top = 0.0108 + r
    lip_plate = rounded_box((x0 + 0.05, top, 0), (0.03, 0.005, 0.022), 0.002)
    keys = [rod((x, top - 0.003, 0), (x, top + 0.0035, 0), 0.0055, segments=10) for x in np.linspace(-0.06, 0.2, 6)]
    return union(body, lip_plate, *keys)


# ---- Figurines (toy size, facing +Z) -------------------------------------------------------------

def airplane() -> Solid:
    """A toy airliner, 19 cm long, 17 cm span, resting on its belly, nose at +Z."""
    y = 0.019
    fuselage = union(hull(ellipsoid((0, y, 0.075), (0.015, 0.016, 0.025)), ellipsoid((0, y, -0.01), (0.019, 0.019, 0.05))),
                     hull(ellipsoid((0, y, -0.01), (0.019, 0.019, 0.05)), ellipsoid((0, y + 0.01, -0.092), (0.006, 0.007, 0.01))))
    wings = slab([(0.0, 0.028), (0.085, -0.012), (0.085, -0.028), (0.0, -0.018), (-0.085, -0.028), (-0.085, -0.012)],
                 0.005).translate([0, y - 0.004, 0])
    tail = slab([(0.0, -0.062), (0.035, -0.086), (0.035, -0.095), (0.0, -0.09), (-0.035, -0.095), (-0.035, -0.086)],
                0.004).translate([0, y + 0.01, 0])
    fin = slab([(-0.06, y + 0.01), (-0.09, y + 0.05), (-0.1, y + 0.05), (-0.098, y + 0.01)], 0.004, axis="x")
    return union(fuselage, wings, tail, fin)


def duck() -> Solid:
    """A rubber duck, 11 cm tall: round body with a raised tail, head on top, bill at +Z."""
    body = floor_cut(hull(ellipsoid((0, 0.038, 0.005), (0.04, 0.034, 0.05)), ball((0, 0.058, -0.052), 0.014)), 0.006)
    head = ball((0, 0.08, 0.025), 0.027, 20)
    bill = ellipsoid((0, 0.073, 0.057), (0.014, 0.006, 0.016), 14)
    return union(body, head, bill)


def elephant() -> Solid:
    """A toy elephant, 13 cm tall: body on four legs, big ears, trunk hanging at +Z, a tail."""
    body = ellipsoid((0, 0.075, -0.005), (0.036, 0.034, 0.056))
    legs = [rod((x, 0, z), (x, 0.07, z), 0.0135, segments=12) for x in (-0.02, 0.02) for z in (-0.038, 0.03)]
    head = ball((0, 0.098, 0.058), 0.029, 18)
    ears = [ellipsoid((s * 0.028, 0.098, 0.048), (0.005, 0.027, 0.021), 14) for s in (-1, 1)]
    trunk = tube([(0, 0.094, 0.08), (0, 0.072, 0.094), (0, 0.048, 0.098), (0, 0.03, 0.094)], [0.012, 0.01, 0.008, 0.007], 10)
    tail = tube([(0, 0.085, -0.058), (0, 0.06, -0.066)], 0.003, 6)
    return union(body, *legs, head, *ears, trunk, tail)


def hand() -> Solid:
    """A hand sculpture, 20 cm, standing on a round stand: fingers up, palm facing +Z, the thumb
    at -X."""
    stand = lathe([(0.04, 0), (0.04, 0.006), (0.036, 0.01)], segments=24)
    wrist = hull(ellipsoid((0, 0.007, 0), (0.026, 0.004, 0.019), 16), ellipsoid((0, 0.06, 0), (0.029, 0.01, 0.02), 16))
    palm = rounded_box((0, 0.095, 0), (0.078, 0.075, 0.026), 0.01)
    fingers = [tube([(x, 0.125, 0.0), (x, top - 0.008, 0.004)], 0.0078, 10)
               for x, top in ((-0.027, 0.196), (-0.009, 0.203), (0.009, 0.199), (0.027, 0.185))]
    thumb = tube([(-0.025, 0.075, 0.003), (-0.048, 0.1, 0.008), (-0.058, 0.125, 0.012)], [0.012, 0.0105, 0.009], 10)
    return union(stand, wrist, palm, *fingers, thumb)


def stanfordbunny() -> Solid:
    """A sitting rabbit in the pose of the Stanford bunny, 15 cm: haunches, chest, head at +Z,
    two long ears laid back, a round tail."""
    body = union(ellipsoid((0, 0.045, -0.01), (0.04, 0.042, 0.052)),
                 *[ellipsoid((s * 0.024, 0.036, -0.024), (0.02, 0.032, 0.036), 14) for s in (-1, 1)])
    chest = ellipsoid((0, 0.055, 0.03), (0.026, 0.042, 0.025), 16)
    head = ellipsoid((0, 0.098, 0.045), (0.022, 0.022, 0.029), 16)
    ears = [tube([(s * 0.01, 0.112, 0.036), (s * 0.013, 0.14, 0.02), (s * 0.014, 0.158, 0.002)], [0.007, 0.008, 0.005], 10)
            for s in (-1, 1)]
    paws = [tube([(s * 0.012, 0.028, 0.034), (s * 0.015, 0.011, 0.046)], [0.009, 0.0085], 10) for s in (-1, 1)]
    tail = ball((0, 0.04, -0.062), 0.011, 10)
    return floor_cut(union(body, chest, head, *ears, *paws, tail), 0.004)


def train() -> Solid:
    """A toy steam locomotive, 17 cm: chassis on six wheels, boiler with chimney and dome in
    front (+Z), cab at the back."""
    r_wheel = 0.014
    chassis = box((0, 0.021, 0), (0.054, 0.012, 0.16))
    wheels = [rod((s * 0.025, r_wheel, z), (s * 0.033, r_wheel, z), r_wheel, segments=14)
              for s in (-1, 1) for z in (-0.05, 0.0, 0.05)]
    boiler = rod((0, 0.05, -0.025), (0, 0.05, 0.075), 0.023, segments=18)
    cab = box((0, 0.058, -0.05), (0.06, 0.064, 0.058))
    roof = box((0, 0.092, -0.05), (0.068, 0.005, 0.066))
    chimney = rod((0, 0.065, 0.058), (0, 0.092, 0.058), 0.0075, 0.0095, 12)
    dome = ball((0, 0.071, 0.02), 0.011, 12)
    buffer = hull(box((0, 0.012, 0.078), (0.05, 0.016, 0.004)), box((0, 0.004, 0.09), (0.05, 0.004, 0.002)))
    return union(chassis, *wheels, boiler, cab, roof, chimney, dome, buffer)


def piggybank() -> Solid:
    """A piggy bank, 17 cm long: round body on four stubby legs, snout at +Z, ears, a coin slot on
    top, a curly tail."""
    body = ellipsoid((0, 0.067, 0), (0.055, 0.052, 0.075), 24)
    legs = [rod((x, 0, z), (x, 0.04, z), 0.012, 0.014, 12) for x in (-0.03, 0.03) for z in (-0.04, 0.04)]
    snout = rod((0, 0.068, 0.06), (0, 0.068, 0.086), 0.018, 0.017, 16)
    ears = [hull(ellipsoid((s * 0.027, 0.108, 0.04), (0.012, 0.006, 0.01), 10), ball((s * 0.034, 0.126, 0.052), 0.003, 6))
            for s in (-1, 1)]
    tail = tube([(0, 0.075, -0.074), (0, 0.085, -0.083), (0.004, 0.09, -0.079)], 0.003, 6)
    slot = box((0, 0.12, -0.005), (0.004, 0.012, 0.032))
    return union(body, *legs, snout, *ears, tail) - slot
