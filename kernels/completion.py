"""Completion of a dense μ field where matching failed: edge-aware scans and the fill rule.

:func:`fill_scan` walks every scanline of one of 8 directions (one thread per line) and
records, at each pixel that is not confident, the nearest confident pixel behind it along
the line: its μ, its plane label, the distance and the strongest edge crossed on the way
(the maximum of an edge map, e.g. a smoothed gradient magnitude). :func:`fill_combine`
reads the 8 records of each pixel: the *reachable* ones are those at most twice (+ 4 px) as
far as the nearest (farther ones lie in another part of the image: a hole at the border of
the co-visible region is not an occlusion strip) whose edge is within ``slack`` of the
weakest among those; of those, the background side — the smallest μ (μ ∝ inverse
depth: farthest) and the others within ``tolerance`` of it — where the nearest record is at
most ``occlusion_steps`` away (an occlusion strip), else all of them. If most of these carry one
plane label, the pixel takes that plane's μ = vᵀx exactly (H = A∞ + e vᵀ: a textureless
region of a plane gets its plane); otherwise their mean μ. Flat 1-D arrays, pixel (r, c) at r·W + c, centre (u, v) = (c, r).

:func:`isolated_matches` marks confident pixels that too few confident neighbours agree
with (a wrong match on its own would spread along the 8 directions).
:func:`structure_jumps` marks the confident pixels next to a jump of μ (in px of transfer)
to any neighbour:
a window matcher fattens the nearer surface there by about its window radius, so the host
takes a band around them out of the confident set and lets the fill rule decide them
anew from the image edges.

:func:`visibility_violations` checks a completed pair of views against each other: a filled
pixel whose μ sends it onto a matched pixel of the other view, whose own μ sends it back onto a
matched pixel elsewhere in this view that is *farther* than the filled one, cannot be: the
other view would see the filled pixel's surface in front of the one it sees there.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

#: Directions of the scans (dr, dc), in the order of the record planes.
SCAN_DIRECTIONS = ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


@wp.func
def transfer_rate(A: wp.mat33d, e: wp.vec3d, c: int, r: int, m: wp.float64):
    """|dx_b/dμ| at pixel (c, r) of structure m, x_b ≅ A x + μ e: pixels of transfer per unit of μ."""
    q = A * wp.vec3d(wp.float64(c), wp.float64(r), wp.float64(1.0)) + m * e
    return wp.length(wp.vec2d(e[0] - q[0] / q[2] * e[2], e[1] - q[1] / q[2] * e[2])) / wp.abs(q[2])


@wp.kernel
def structure_jumps(
    mu: wp.array(dtype=wp.float32),  # (H*W,)
    confident: wp.array(dtype=wp.int32),  # (H*W,)
    width: int,
    height: int,
    A: wp.mat33d,  # this view → the other: x_b ≅ A x + μ e
    e: wp.vec3d,
    threshold: float,  # px of transfer
    jump: wp.array(dtype=wp.int32),  # (H*W,) out: 1 at a confident pixel whose 4-neighbour's μ (confident or
    # not: an occlusion strip the left–right check rejected keeps the μ the sweep gave it) moves x_b by more
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    m = wp.float64(mu[n])
    rate = transfer_rate(A, e, c, r, m)
    biggest = wp.float64(0.0)
    if c > 0:
        biggest = wp.max(biggest, wp.abs(wp.float64(mu[n - 1]) - m))
    if c < width - 1:
        biggest = wp.max(biggest, wp.abs(wp.float64(mu[n + 1]) - m))
    if r > 0:
        biggest = wp.max(biggest, wp.abs(wp.float64(mu[n - width]) - m))
    if r < height - 1:
        biggest = wp.max(biggest, wp.abs(wp.float64(mu[n + width]) - m))
    jump[n] = wp.where(confident[n] != 0 and biggest * rate > wp.float64(threshold), 1, 0)


@wp.kernel
def isolated_matches(
    mu: wp.array(dtype=wp.float32),  # (H*W,)
    confident: wp.array(dtype=wp.int32),  # (H*W,)
    width: int,
    height: int,
    A: wp.mat33d,  # this view → the other: x_b ≅ A x + μ e
    e: wp.vec3d,
    threshold: float,  # px of transfer
    min_agree: int,
    isolated: wp.array(dtype=wp.int32),  # (H*W,) out: 1 at a confident pixel with fewer than min_agree
    # confident 8-neighbours whose μ moves x_b by at most threshold
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    m = wp.float64(mu[n])
    rate = transfer_rate(A, e, c, r, m)
    agree = wp.int32(0)
    for dr in range(-1, 2):
        for dc in range(-1, 2):
            rr = r + dr
            cc = c + dc
            if (dr != 0 or dc != 0) and rr >= 0 and rr < height and cc >= 0 and cc < width:
                o = rr * width + cc
                if confident[o] != 0 and wp.abs(wp.float64(mu[o]) - m) * rate <= wp.float64(threshold):
                    agree += 1
    isolated[n] = wp.where(confident[n] != 0 and agree < min_agree, 1, 0)


@wp.func
def nearest_pixel(q: wp.vec3d, width: int, height: int):
    """The pixel (c, r) nearest the point q ≅ (u, v, 1), or (−1, −1) where q is behind the camera
    or outside the image (pixel centres at integers; halves round up)."""
    if q[2] <= wp.float64(0.0):
        return wp.vec2i(-1, -1)
    x = wp.floor(q[0] / q[2] + wp.float64(0.5))
    y = wp.floor(q[1] / q[2] + wp.float64(0.5))
    # tested as floats: a point far off the image must not reach int (it would overflow)
    if not (x >= wp.float64(0.0) and x < wp.float64(width) and y >= wp.float64(0.0) and y < wp.float64(height)):
        return wp.vec2i(-1, -1)
    return wp.vec2i(int(x), int(y))


@wp.kernel
def visibility_violations(
    mu: wp.array(dtype=wp.float32),  # (H*W,) completed μ of this view
    matched: wp.array(dtype=wp.int32),  # (H*W,) 1 where μ is matched (not filled)
    width: int,
    height: int,
    mu_b: wp.array(dtype=wp.float32),  # (H_b*W_b,) completed μ of the other view
    matched_b: wp.array(dtype=wp.int32),  # (H_b*W_b,)
    width_b: int,
    height_b: int,
    A: wp.mat33d,  # this view → the other: x_b ≅ A x + μ e
    e: wp.vec3d,
    A_b: wp.mat33d,  # the other view → this one: x ≅ A_b x_b + μ_b e_b
    e_b: wp.vec3d,
    tolerance: float,  # px of transfer
    gap: float,  # px: the surface the other view sees must lie farther than this from the pixel in this view
    violation: wp.array(dtype=wp.int32),  # (H*W,) out: 1 at a filled pixel whose μ puts it in front of the
    # surface the other view sees where it lands (a matched pixel of the other view, matched here too)
):
    n = wp.tid()
    violation[n] = 0
    if matched[n] != 0:
        return
    r = n / width
    c = n - r * width
    m = wp.float64(mu[n])
    b = nearest_pixel(A * wp.vec3d(wp.float64(c), wp.float64(r), wp.float64(1.0)) + m * e, width_b, height_b)
    if b[0] < 0:
        return
    nb = b[1] * width_b + b[0]
    if matched_b[nb] == 0:
        return
    q = A_b * wp.vec3d(wp.float64(b[0]), wp.float64(b[1]), wp.float64(1.0)) + wp.float64(mu_b[nb]) * e_b
    a = nearest_pixel(q, width, height)  # where the surface the other view sees lies in this view
    if a[0] < 0:
        return
    na = a[1] * width + a[0]
    dc = wp.float64(a[0] - c)
    dr = wp.float64(a[1] - r)
    if matched[na] == 0 or wp.sqrt(dc * dc + dr * dr) <= wp.float64(gap):
        return
    if (m - wp.float64(mu[na])) * transfer_rate(A, e, c, r, m) > wp.float64(tolerance):  # μ ∝ inverse depth
        violation[n] = 1


@wp.func
def scan_start(t: int, dr: int, dc: int, width: int, height: int):
    """First pixel (r, c) of scanline t of direction (dr, dc)."""
    r = wp.int32(0)
    c = wp.int32(0)
    if dr == 0:
        r = t
        c = wp.where(dc > 0, 0, width - 1)
    elif dc == 0:
        c = t
        r = wp.where(dr > 0, 0, height - 1)
    elif t < width:
        r = wp.where(dr > 0, 0, height - 1)
        c = t
    else:
        r = wp.where(dr > 0, t - width + 1, height - 2 - (t - width))
        c = wp.where(dc > 0, 0, width - 1)
    return wp.vec2i(r, c)


@wp.kernel
def fill_scan(
    mu: wp.array(dtype=wp.float32),  # (H*W,)
    confident: wp.array(dtype=wp.int32),  # (H*W,) 1 where μ is kept
    label: wp.array(dtype=wp.int32),  # (H*W,) plane of a confident pixel, −1 for none
    edge: wp.array(dtype=wp.float32),  # (H*W,) edge strength
    width: int,
    height: int,
    dr: int,
    dc: int,
    max_steps: int,  # records farther than this are dropped
    plane_offset: int,  # direction index · H*W
    hit_mu: wp.array(dtype=wp.float32),  # (8*H*W,) out
    hit_label: wp.array(dtype=wp.int32),  # out
    hit_dist: wp.array(dtype=wp.int32),  # out: steps to the confident pixel, −1 for none
    hit_edge: wp.array(dtype=wp.float32),  # out: strongest edge crossed
):
    t = wp.tid()
    start = scan_start(t, dr, dc, width, height)
    r = start[0]
    c = start[1]
    m = wp.float32(0.0)
    lab = wp.int32(-1)
    dist = wp.int32(-1)
    strongest = wp.float32(0.0)
    while r >= 0 and r < height and c >= 0 and c < width:
        n = r * width + c
        if confident[n] != 0:
            m = mu[n]
            lab = label[n]
            dist = wp.int32(0)
            strongest = wp.float32(0.0)
        elif dist >= 0:
            dist = dist + 1
            strongest = wp.max(strongest, edge[n])
            if dist > max_steps:
                dist = wp.int32(-1)
        o = plane_offset + n
        hit_mu[o] = m
        hit_label[o] = lab
        hit_dist[o] = dist
        hit_edge[o] = strongest
        r = r + dr
        c = c + dc


@wp.kernel
def fill_combine(
    mu: wp.array(dtype=wp.float32),  # (H*W,) matched μ
    confidence: wp.array(dtype=wp.float32),  # (H*W,) of the match
    confident: wp.array(dtype=wp.int32),  # (H*W,)
    hit_mu: wp.array(dtype=wp.float32),  # (8*H*W,) fill_scan records
    hit_label: wp.array(dtype=wp.int32),
    hit_dist: wp.array(dtype=wp.int32),
    hit_edge: wp.array(dtype=wp.float32),
    planes: wp.array(dtype=wp.vec3d),  # (P,) μ = vᵀx of each plane label
    width: int,
    slack: float,  # edge strength above the weakest that still counts as reachable
    tolerance: float,  # μ within this of the smallest reachable one are averaged
    occlusion_steps: int,  # a pixel farther than this from every record is no occlusion strip: all reachable count
    fallback: float,  # μ where no record reaches (confidence 0)
    plane_confidence: float,  # confidence of a pixel given its plane's μ
    fill_confidence: float,  # of a pixel filled from the background side
    out_mu: wp.array(dtype=wp.float32),  # (H*W,) out
    out_confidence: wp.array(dtype=wp.float32),  # out
    out_source: wp.array(dtype=wp.int32),  # out: 0 matched, 1 plane, 2 background side, 3 none
):
    n = wp.tid()
    count = mu.shape[0]  # pixels per record plane: H*W
    if confident[n] != 0:
        out_mu[n] = mu[n]
        out_confidence[n] = confidence[n]
        out_source[n] = 0
        return
    nearest = wp.int32(1 << 30)
    for k in range(8):
        o = k * count + n
        if hit_dist[o] >= 0:
            nearest = wp.min(nearest, hit_dist[o])
    if nearest == (1 << 30):
        out_mu[n] = fallback
        out_confidence[n] = 0.0
        out_source[n] = 3
        return
    reach = 2 * nearest + 4  # records much farther than the nearest are another part of the image
    weakest = wp.float32(1.0e30)
    for k in range(8):
        o = k * count + n
        if hit_dist[o] >= 0 and hit_dist[o] <= reach:
            weakest = wp.min(weakest, hit_edge[o])
    limit = weakest + slack
    lowest = wp.float32(1.0e30)
    for k in range(8):
        o = k * count + n
        if hit_dist[o] >= 0 and hit_dist[o] <= reach and hit_edge[o] <= limit:
            lowest = wp.min(lowest, hit_mu[o])
    far = lowest + tolerance  # the background side: the farthest reachable records …
    if nearest > occlusion_steps:  # … unless the hole is no occlusion strip (a region the other view misses)
        far = wp.float32(1.0e30)
    members = wp.int32(0)
    total = wp.float32(0.0)
    best_label = wp.int32(-1)
    best_votes = wp.int32(0)
    for k in range(8):
        o = k * count + n
        if hit_dist[o] >= 0 and hit_dist[o] <= reach and hit_edge[o] <= limit and hit_mu[o] <= far:
            members += 1
            total += hit_mu[o]
            lab = hit_label[o]
            if lab >= 0:
                votes = wp.int32(0)
                for q in range(8):
                    oq = q * count + n
                    if (
                        hit_dist[oq] >= 0
                        and hit_dist[oq] <= reach
                        and hit_edge[oq] <= limit
                        and hit_mu[oq] <= far
                        and hit_label[oq] == lab
                    ):
                        votes += 1
                if votes > best_votes:
                    best_votes = votes
                    best_label = lab
    r = n / width
    c = n - r * width
    if best_label >= 0 and 2 * best_votes >= members and best_votes >= wp.min(2, members):
        v = planes[best_label]
        out_mu[n] = wp.float32(v[0] * wp.float64(c) + v[1] * wp.float64(r) + v[2])  # H = A∞ + e vᵀ: μ = vᵀx
        out_confidence[n] = plane_confidence
        out_source[n] = 1
        return
    out_mu[n] = total / wp.float32(members)
    out_confidence[n] = fill_confidence
    out_source[n] = 2
