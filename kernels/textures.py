"""Procedural textures of the ray-cast ground-truth scenes, evaluated at a hit point.

A surface carries a :class:`Material`: a kind, a feature size, three colours and a seed.
Texture coordinates ``(a, b)`` are metres along the two unit tangent axes of the surface
from its origin, so a texture is fixed to the surface, the same in every view.

Band limiting: each texture takes the extents ``w_a``, ``w_b`` (metres) of the pixel's
footprint along its two axes (from ray differentials, kernels/raycast.py), widened by
``FOOTPRINT`` for the pixel's own box. An octave of Perlin noise of frequency f (cycles per
metre) is weighted ``clamp((BAND_STOP − f w) / (BAND_STOP − BAND_PASS), 0, 1)`` with w the
geometric mean of the extents: whole below a quarter cycle per pixel, gone at half a cycle
(the Nyquist limit), so faded octaves leave their mean, not aliases. Edges (mortar, checker
squares, tile joints) are filtered analytically along each axis with a tent of half-width
``EDGE`` extents (box ⊗ box: the second difference of the pattern's second integral), and a
pattern whose period nears two pixels fades to its mean, as do per-cell colours. Separable
patterns filter exactly as products of 1-D filters. Supersampling in the renderer handles
the edges of surfaces.

Kinds: ``NOISE`` multi-octave gradient noise between two colours, with a third colour's
low-frequency tint; ``BRICKS`` running bond, a colour per brick, mortar, grain; ``CHECKER``
squares of two colours modulated by noise; ``TILES`` square tiles, a colour per tile, grout;
``MARBLE`` turbulent bands.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

NOISE = wp.constant(0)
BRICKS = wp.constant(1)
CHECKER = wp.constant(2)
TILES = wp.constant(3)
MARBLE = wp.constant(4)
OCTAVES = wp.constant(7)  # of each noise, from its base frequency up
FOOTPRINT = wp.constant(1.3)  # widens the filters by the pixel's box (resampling within 0.6 dB of 9 rays/pixel)
EDGE = wp.constant(1.5)  # tent half-width of the edge filter, in footprints
BAND_PASS = wp.constant(0.25)  # cycles per pixel kept whole…
BAND_STOP = wp.constant(0.5)  # …and removed (Nyquist)
GRAIN = wp.constant(0.5)  # relative amplitude of the fine detail on every kind…
GRAIN_ADD = wp.constant(0.15)  # …and its absolute part, which dark colours need
GRAIN_GAIN = wp.constant(0.8)  # its octaves fall slowly: detail down to the pixel


@wp.struct
class Material:
    kind: int  # NOISE | BRICKS | CHECKER | TILES | MARBLE
    seed: int
    scale: float  # feature size, metres (brick length, square side, noise base wavelength)
    origin: wp.vec3d  # texture-space origin on the surface, world
    axis_a: wp.vec3d  # unit tangent axes of the surface, world
    axis_b: wp.vec3d
    colour_a: wp.vec3  # linear RGB in [0, 1]
    colour_b: wp.vec3
    colour_c: wp.vec3


@wp.func
def octave_weight(frequency: float, w: float):
    """Weight of detail at ``frequency`` (cycles/m) for a footprint ``w`` (m)."""
    q = frequency * w  # cycles per pixel
    return wp.clamp((BAND_STOP - q) / (BAND_STOP - BAND_PASS), 0.0, 1.0)


@wp.func
def fbm(seed: int, a: float, b: float, base: float, w: float, octaves: int, gain: float):
    """Band-limited fractal gradient noise, about [-1, 1]: ``octaves`` octaves from frequency
    ``base`` (cycles/m) up, each ``gain`` times the amplitude of the one below."""
    state = wp.rand_init(seed)
    total = float(0.0)  # noqa: UP018 -- Warp: a constructor makes a variable a loop may change
    amplitude = float(0.55)  # noqa: UP018
    frequency = base
    for k in range(octaves):
        g = octave_weight(frequency, w)
        if g > 0.0:
            p = wp.vec2(a * frequency + 31.7 * float(k), b * frequency - 17.3 * float(k))
            total += g * amplitude * wp.noise(state, p)
        amplitude *= gain
        frequency *= 2.0
    return total


@wp.func
def pulse_second_integral(x: float, period: float, width: float):
    """∫₀ˣ∫₀ˢ of the pulse train that is 1 on ``[0, width)`` of every ``period`` (any sign of x)."""
    c = wp.floor(x / period)
    r = x - c * period
    G_r = wp.where(r <= width, 0.5 * r * r, width * r - 0.5 * width * width)  # ∫₀ʳ min(s, width) ds
    G_p = width * period - 0.5 * width * width
    return width * period * 0.5 * c * (c - 1.0) + c * G_p + c * width * r + G_r


@wp.func
def filtered_pulse(x: float, period: float, width: float, w: float):
    """The pulse train (1 on ``[0, width)`` of every ``period``) filtered for footprint ``w``, in
    [0, 1]: a tent of half-width ``EDGE · w`` (box ⊗ box: the second difference of the second
    integral), faded to its mean ``width / period`` as the period nears ``1 / BAND_STOP`` pixels."""
    x0 = x - wp.floor(x / period) * period  # the train is periodic: keep the integrals small
    h = wp.max(EDGE * w, 1.0e-4 * period)
    tent = (
        pulse_second_integral(x0 + h, period, width)
        - 2.0 * pulse_second_integral(x0, period, width)
        + pulse_second_integral(x0 - h, period, width)
    ) / (h * h)
    return wp.lerp(width / period, wp.clamp(tent, 0.0, 1.0), octave_weight(1.0 / period, w))


@wp.func
def cell_random(seed: int, i: float, j: float):
    """A uniform [0, 1) value per integer cell (i, j)."""
    state = wp.rand_init(seed, int(i) * 92821 + int(j) * 6151 + 7)
    return wp.randf(state)


@wp.func
def shade(m: Material, a: float, b: float, w_a: float, w_b: float):
    """Colour of material ``m`` at texture coordinates (a, b) (m) for a pixel footprint of
    extents ``w_a``, ``w_b`` (m) along the two axes."""
    s = m.scale
    w_a = w_a * FOOTPRINT
    w_b = w_b * FOOTPRINT
    w = wp.sqrt(w_a * w_b)  # geometric mean: measured better than the max for resampling and contrast
    grain = fbm(m.seed + 1, a, b, 3.0 / s, w, OCTAVES, GRAIN_GAIN)  # fine detail everywhere
    colour = wp.vec3(0.0)
    if m.kind == NOISE:
        n = fbm(m.seed, a, b, 1.0 / s, w, OCTAVES, 0.62)
        tint = fbm(m.seed + 2, a, b, 0.5 / s, w, 3, 0.62)
        colour = wp.lerp(m.colour_a, m.colour_b, wp.clamp(0.5 + 0.8 * n, 0.0, 1.0)) * (1.0 + GRAIN * grain)
        colour = colour + 0.35 * tint * m.colour_c
    elif m.kind == BRICKS or m.kind == TILES:
        height = s / 3.0
        joint = s / 16.0
        if m.kind == TILES:
            height = s
            joint = s / 12.0
        # cells change colour in the middle of the joints, where the mortar hides the step
        row = wp.floor((b - 0.5 * joint) / height)
        shift = float(0.0)  # noqa: UP018 -- Warp: assigned again below
        if m.kind == BRICKS:
            shift = 0.5 * s * (row - 2.0 * wp.floor(0.5 * row))
        col = wp.floor((a + shift - 0.5 * joint) / s)
        cells = octave_weight(1.0 / height, w_b) * octave_weight(
            1.0 / s, w_a
        )  # per-cell colours fade to their mean when cells get small
        r = 0.5 + cells * (cell_random(m.seed, row, col) - 0.5)
        body = wp.lerp(m.colour_a, m.colour_b, r) * (1.0 + cells * 0.3 * (cell_random(m.seed + 5, row, col) - 0.5))
        body = body * (1.0 + GRAIN * grain)
        # mortar where either joint is: 1 − (1 − m_rows)(1 − m_columns), each filtered
        mortar_rows = filtered_pulse(b, height, joint, w_b)
        mortar_cols = filtered_pulse(a + shift, s, joint, w_a)
        mortar = 1.0 - (1.0 - mortar_rows) * (1.0 - mortar_cols)
        colour = wp.lerp(body, m.colour_c * (1.0 + 0.2 * grain), mortar)
    elif m.kind == CHECKER:
        sa = 2.0 * filtered_pulse(a, 2.0 * s, s, w_a) - 1.0
        sb = 2.0 * filtered_pulse(b, 2.0 * s, s, w_b) - 1.0
        c = 0.5 - 0.5 * sa * sb  # the filter of the XOR: the product of the 1-D filters (separable)
        n = fbm(m.seed, a, b, 1.5 / s, w, OCTAVES, 0.62)
        colour = wp.lerp(m.colour_a, m.colour_b, c) * (1.0 + 0.4 * n + GRAIN * grain)
    else:  # MARBLE
        n = fbm(m.seed, a, b, 1.0 / s, w, OCTAVES, 0.62)
        phase = 6.2831853 * (a + 0.4 * b) / s + 5.0 * n
        band = 0.5 + 0.5 * octave_weight(1.0 / s, wp.max(w_a, w_b)) * wp.sin(phase)
        colour = wp.lerp(m.colour_a, m.colour_b, band) * (1.0 + GRAIN * grain)
    colour = colour + wp.vec3(GRAIN_ADD * grain)
    return wp.vec3(wp.clamp(colour[0], 0.0, 1.0), wp.clamp(colour[1], 0.0, 1.0), wp.clamp(colour[2], 0.0, 1.0))
