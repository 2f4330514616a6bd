"""Collision model (fps_coords.collision): hand cases on the real woks, an independent pure-Python
reference on random configurations, the fiducial sweep, the folded state and the resolution step.

Tolerances: separations agree to 1e-9 mm (double-precision geometry of ~300 mm coordinates).
Every random generator is seeded.
"""

import math

import numpy as np
import pytest

from fps_coords.calibration import load_metrology
from fps_coords.collision import (GFA_CHIP_HALF_WIDTH, CollisionModel, Conflict, beta_segment_length,
                                  gfa_collision_segments, segment_distance)
from fps_coords.errors import ConfigurationError, InputError
from fps_coords.positioner import tangent_to_positioner
from fps_coords.tangent import wok_to_tangent

TOL = 1e-9  # mm


#: The GFA modelled by its chip edge alone (0.5 mm buffer), which no robot can reach: the reference
#: checks below compare robot-robot and robot-fiducial separations with no GFA term in the way. The
#: library's default, the camera housing (51.8 / 56.5 mm, 2 mm), is tested with its own reference.
CHIP_ONLY = dict(gfa_buffer=0.5, gfa_edge_distance=GFA_CHIP_HALF_WIDTH, gfa_half_length=GFA_CHIP_HALF_WIDTH)


@pytest.fixture(scope="module")
def apo():
    return CollisionModel("APO", **CHIP_ONLY)


@pytest.fixture(scope="module")
def lco():
    return CollisionModel("LCO", **CHIP_ONLY)


# --------------------------------------------------------------------------- an independent reference
def ref_segment_distance(p0, p1, q0, q1):
    """Distance between segments by minimising |p0 + s d1 - q0 - t d2| over the unit square:
    the interior stationary point if it lies inside, else the best of the four edges."""
    d1 = (p1[0] - p0[0], p1[1] - p0[1])
    d2 = (q1[0] - q0[0], q1[1] - q0[1])
    r = (p0[0] - q0[0], p0[1] - q0[1])

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1]

    def at(s, t):
        return math.hypot(r[0] + s * d1[0] - t * d2[0], r[1] + s * d1[1] - t * d2[1])

    def clamp(x):
        return min(1.0, max(0.0, x))

    a, b, e = dot(d1, d1), dot(d1, d2), dot(d2, d2)
    c, f = dot(d1, r), dot(d2, r)
    best = math.inf
    det = a * e - b * b
    if det > 1e-12 * max(a * e, 1e-300):
        s = (b * f - c * e) / det
        t = (a * f - b * c) / det
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            best = at(s, t)
    for s in (0.0, 1.0):  # edges s fixed: best t
        t = clamp((f + s * b) / e) if e > 0 else 0.0
        best = min(best, at(s, t))
    for t in (0.0, 1.0):  # edges t fixed: best s
        s = clamp((t * b - c) / a) if a > 0 else 0.0
        best = min(best, at(s, t))
    return best


def ref_beta_segment(r, k, alpha, beta, length):
    """Beta segment (start, end) of robot row k in wok mm, from the metrology row by hand."""
    a = math.radians(alpha + r.alpha_offset[k])
    ab = a + math.radians(beta + r.beta_offset[k])
    la = r.alpha_length[k]
    pts = []
    for tx, ty in ((la * math.cos(a), la * math.sin(a)),
                   (la * math.cos(a) + length * math.cos(ab), la * math.sin(a) + length * math.sin(ab))):
        u, v = tx + r.offset[k, 0], ty + r.offset[k, 1]
        (xx, xy), (yx, yy) = r.x_hat[k], r.y_hat[k]
        det = xx * yy - xy * yx
        pts.append(((yy * u - xy * v) / det + r.origin[k, 0], (-yx * u + xx * v) / det + r.origin[k, 1]))
    return pts


def ref_gfa_segments(metrology, edge, half):
    """GFA collision segments by hand: the square edge (+-edge along x_hat / y_hat) nearest the wok centre."""
    out = []
    g = metrology.gfas
    for k in range(len(g.gfa_id)):
        o, xh, yh = g.origin[k], g.x_hat[k], g.y_hat[k]
        best = None
        for nrm, along in ((xh, yh), (-xh, yh), (yh, xh), (-yh, xh)):
            mid = o + edge * nrm
            if best is None or math.hypot(*mid) < math.hypot(*best[0]):
                best = (mid, along)
        mid, along = best
        out.append((tuple(mid - half * along), tuple(mid + half * along)))
    return out


def ref_check(metrology, alpha, beta, buffers, fid_buffer, gfa_buffer, gfa_edge=GFA_CHIP_HALF_WIDTH,
              gfa_half=GFA_CHIP_HALF_WIDTH):
    """Every pair, pure Python: {(i, j): sep} robot pairs, {(i, f): sep}, {(i, g): sep} with sep < 0."""
    r = metrology.robots
    n = len(r)
    segs = [ref_beta_segment(r, k, alpha[k], beta[k], 16.2 - (math.sqrt(buffers[k] ** 2 + 0.09) - 0.55))
            for k in range(n)]
    box = [(min(s[0][0], s[1][0]), max(s[0][0], s[1][0]), min(s[0][1], s[1][1]), max(s[0][1], s[1][1]))
           for s in segs]
    robots, fids, gfas = {}, {}, {}
    for i in range(n):
        bi = box[i]
        for j in range(i + 1, n):
            bj = box[j]
            gap = max(bj[0] - bi[1], bi[0] - bj[1], bj[2] - bi[3], bi[2] - bj[3])
            if gap >= buffers[i] + buffers[j]:  # the boxes are at least that far apart
                continue
            sep = ref_segment_distance(*segs[i], *segs[j]) - buffers[i] - buffers[j]
            if sep < 0:
                robots[(i, j)] = sep
        for f, p in enumerate(metrology.fiducials.xy):
            sep = ref_segment_distance(*segs[i], p, p) - buffers[i] - fid_buffer
            if sep < 0:
                fids[(i, f)] = sep
        for g, (p, q) in enumerate(ref_gfa_segments(metrology, gfa_edge, gfa_half)):
            sep = ref_segment_distance(*segs[i], p, q) - buffers[i] - gfa_buffer
            if sep < 0:
                gfas[(i, g)] = sep
    return robots, fids, gfas


def as_dict(pairs, seps):
    return {(int(a), int(b)): float(s) for (a, b), s in zip(pairs, seps)}


# --------------------------------------------------------------------------- segment distance
@pytest.mark.parametrize("p0, p1, q0, q1, expected", [
    ((0, 0), (2, 0), (1, -1), (1, 1), 0.0),  # crossing
    ((0, 0), (2, 0), (0, 3), (2, 3), 3.0),  # parallel, overlapping projections
    ((0, 0), (2, 0), (5, 4), (7, 4), 5.0),  # parallel, disjoint: endpoint to endpoint (3, 4)
    ((0, 0), (2, 0), (5, 0), (9, 0), 3.0),  # collinear, disjoint
    ((0, 0), (4, 0), (1, 0), (9, 0), 0.0),  # collinear, overlapping
    ((0, 0), (2, 0), (1, 2), (1, 2), 2.0),  # point over the middle
    ((0, 0), (0, 0), (3, 4), (3, 4), 5.0),  # two points
    ((0, 0), (2, 0), (2, 0), (3, 5), 0.0),  # touching at an endpoint
    ((0, 0), (2, 0), (1, 1), (3, 3), 1.0),  # T-ish, endpoint nearest
])
def test_segment_distance_hand_cases(p0, p1, q0, q1, expected):
    assert segment_distance(p0, p1, q0, q1) == pytest.approx(expected, abs=1e-12)
    assert segment_distance(q1, q0, p1, p0) == pytest.approx(expected, abs=1e-12)  # symmetric


def test_segment_distance_matches_reference_random():
    rng = np.random.default_rng(5)
    pts = rng.uniform(-10, 10, (4000, 4, 2))
    # make some parallel, collinear and degenerate on purpose
    pts[:500, 3] = pts[:500, 2] + (pts[:500, 1] - pts[:500, 0]) * rng.uniform(-2, 2, (500, 1))
    pts[500:800, 2:] = pts[500:800, :2] + rng.uniform(0, 1, (300, 1, 1)) * (pts[500:800, 1:2] - pts[500:800, :1])
    pts[800:900, 1] = pts[800:900, 0]
    pts[900:1000, 3] = pts[900:1000, 2]
    got = segment_distance(pts[:, 0], pts[:, 1], pts[:, 2], pts[:, 3])
    want = np.array([ref_segment_distance(*p) for p in pts.tolist()])
    assert np.abs(got - want).max() < 1e-9


def test_segment_distance_rejects_bad_shapes():
    with pytest.raises(InputError):
        segment_distance([0, 0, 0], [1, 1], [0, 0], [1, 1])


# --------------------------------------------------------------------------- hand cases on the wok
def _neighbours_with_zero_beta(model):
    """The first neighbour pair (rows) whose beta offsets are <= 0, so physical beta 0 is a
    commandable pose (commanded beta = -beta_offset in [0, 180])."""
    r = model.robots
    for i, j in model.robot_pairs:
        d = np.hypot(*(model.alpha_axis[j] - model.alpha_axis[i]))
        if d < 22.5 and r.beta_offset[i] <= 0 and r.beta_offset[j] <= 0:
            return int(i), int(j)
    raise AssertionError("no suitable pair")


def _pose(r, k, direction_wok, beta_phys):
    """Commanded (alpha, beta) of robot row k: alpha arm along wok direction (radians), physical beta (deg)."""
    e = np.array([math.cos(direction_wok), math.sin(direction_wok)])
    theta = math.degrees(math.atan2(r.y_hat[k] @ e, r.x_hat[k] @ e))  # that direction in the tangent frame
    return (theta - r.alpha_offset[k]) % 360.0, beta_phys - r.beta_offset[k]


def _hand_config(model, i, j, dir_i, dir_j):
    a = np.zeros(model.n_robots)
    b = np.full(model.n_robots, 180.0)
    a[i], b[i] = _pose(model.robots, i, dir_i, 0.0)
    a[j], b[j] = _pose(model.robots, j, dir_j, 0.0)
    return a, b


def test_hand_cases_on_apo(apo):
    r = apo.robots
    i, j = _neighbours_with_zero_beta(apo)
    d_ij = apo.alpha_axis[j] - apo.alpha_axis[i]
    dist = float(np.hypot(*d_ij))
    th = math.atan2(d_ij[1], d_ij[0])
    la_i, la_j = r.alpha_length[i], r.alpha_length[j]
    length = beta_segment_length(2.0)
    assert dist == pytest.approx(22.4, abs=0.1)

    # 1. arms pointing at each other along the line of centres: collinear, overlapping -> distance 0
    a, b = _hand_config(apo, i, j, th, th + math.pi)
    rep = apo.check(a, b)
    assert rep.collided[i] and rep.collided[j] and rep.collided.sum() == 2
    assert as_dict(rep.robot_pairs, rep.robot_separation) == {(i, j): pytest.approx(-4.0, abs=TOL)}

    # 2. rotated apart (both pointing away): collinear gap dist + la_i + la_j; the pair no longer
    # collides (the arms may now reach other neighbours: only the pair is checked)
    a, b = _hand_config(apo, i, j, th + math.pi, th)
    rep = apo.check(a, b)
    assert [i, j] not in rep.robot_pairs.tolist()
    sep = apo.pair_separations(a, b)[0][(apo.robot_pairs == (i, j)).all(1)][0]
    assert sep == pytest.approx(dist + la_i + la_j - 4.0, abs=TOL)

    # 3. i pointing at j, j pointing away: collinear gap dist + la_j - la_i - L
    a, b = _hand_config(apo, i, j, th, th)
    sep = apo.pair_separations(a, b)[0][(apo.robot_pairs == (i, j)).all(1)][0]
    assert sep == pytest.approx(dist + la_j - la_i - length - 4.0, abs=TOL)

    # 4. both perpendicular to the line of centres, same side: parallel, overlapping -> dist
    a, b = _hand_config(apo, i, j, th + math.pi / 2, th + math.pi / 2)
    sep = apo.pair_separations(a, b)[0][(apo.robot_pairs == (i, j)).all(1)][0]
    assert sep == pytest.approx(dist - 4.0, abs=TOL)

    # 5. perpendicular, opposite sides: parallel, disjoint -> start to start
    a, b = _hand_config(apo, i, j, th + math.pi / 2, th - math.pi / 2)
    sep = apo.pair_separations(a, b)[0][(apo.robot_pairs == (i, j)).all(1)][0]
    assert sep == pytest.approx(math.hypot(dist, la_i + la_j) - 4.0, abs=TOL)


def test_parallel_collision_with_per_robot_buffers():
    m = load_metrology("APO")
    base = CollisionModel(m)
    i, j = _neighbours_with_zero_beta(base)
    pid = m.robots.positioner_id
    big = CollisionModel(m, buffers={int(pid[i]): 12.0, int(pid[j]): 11.5})
    arr = np.full(len(pid), 2.0)
    arr[[i, j]] = 12.0, 11.5
    assert np.array_equal(CollisionModel(m, buffers=arr).buffers, big.buffers)
    d_ij = big.alpha_axis[j] - big.alpha_axis[i]
    th = math.atan2(d_ij[1], d_ij[0])
    a, b = _hand_config(big, i, j, th + math.pi / 2, th + math.pi / 2)
    rep = big.check(a, b)  # (such big buffers also reach other neighbours; look at the pair)
    assert as_dict(rep.robot_pairs, rep.robot_separation)[(i, j)] == pytest.approx(
        float(np.hypot(*d_ij)) - 23.5, abs=TOL)
    assert big.segment_length[i] == pytest.approx(16.2 - (math.sqrt(144.09) - 0.55), abs=1e-12)


def test_buffer_validation():
    m = load_metrology("APO")
    with pytest.raises(InputError):
        CollisionModel(m, buffer=-1.0)
    with pytest.raises(InputError):
        CollisionModel(m, buffer=30.0)  # no beta segment left
    with pytest.raises(ConfigurationError):
        CollisionModel(m, buffers={999999: 1.0})
    with pytest.raises(InputError):
        CollisionModel(m, buffers=np.ones(3))
    with pytest.raises(InputError):
        CollisionModel(m, fallback_beta=200.0)


def test_angle_input_validation(apo):
    with pytest.raises(InputError):
        apo.check(np.zeros(3), np.zeros(3))
    with pytest.raises(InputError):
        apo.check("a", 0.0)


def test_invalid_poses_are_never_clean(apo):
    a = np.zeros(apo.n_robots)
    b = np.full(apo.n_robots, 180.0)
    a[7] = np.nan
    rep = apo.check(a, b)
    assert rep.invalid[7] and rep.invalid.sum() == 1 and not rep.clean
    b2 = b.copy()
    b2[3] = 181.0
    assert apo.check(0.0, b2).invalid[3] and not apo.check(0.0, b2).clean


# --------------------------------------------------------------------------- fiducials
def test_fiducial_blocks_exactly_the_poses_that_reach_it(apo):
    r = apo.robots
    # the robot / fiducial pair closest together
    d = np.hypot(*(apo.alpha_axis[:, None, :] - apo.fiducial_xy[None]).transpose(2, 0, 1))
    k, f = np.unravel_index(np.argmin(d), d.shape)
    p = tuple(apo.fiducial_xy[f])
    length = beta_segment_length(2.0)
    base_a = np.zeros(apo.n_robots)
    base_b = np.full(apo.n_robots, 180.0)
    blocked_model, blocked_ref = set(), set()
    for al in np.arange(0.0, 360.0, 6.0):
        for be in np.arange(0.0, 90.1, 4.5):
            a, b = base_a.copy(), base_b.copy()
            a[k], b[k] = al, be
            rep = apo.check(a, b)
            fid = as_dict(rep.fiducial_pairs, rep.fiducial_separation)
            seg = ref_beta_segment(r, k, al, be, length)
            want = ref_segment_distance(*seg, p, p) - 3.5
            assert abs(want) > 1e-6  # no pose on the boundary: the comparison is unambiguous
            if want < 0:
                blocked_ref.add((al, be))
                assert fid[(k, f)] == pytest.approx(want, abs=TOL)
            if (k, f) in fid:
                blocked_model.add((al, be))
    assert blocked_ref and blocked_model == blocked_ref
    assert len(blocked_ref) < 1260  # and the fiducial does not block everything


# --------------------------------------------------------------------------- random configurations
@pytest.mark.parametrize("site, seed", [("APO", 1), ("APO", 2), ("LCO", 3)])
def test_random_configurations_match_reference(site, seed, request):
    model = request.getfixturevalue(site.lower())
    m = model.metrology
    rng = np.random.default_rng(seed)
    n = model.n_robots
    alpha = rng.uniform(0, 360, n)
    beta = rng.uniform(0, 180, n)
    rep = model.check(alpha, beta)
    robots, fids, gfas = ref_check(m, alpha, beta, model.buffers, 1.5, 0.5)
    assert len(robots) > 50  # the test is not vacuous
    got = as_dict(rep.robot_pairs, rep.robot_separation)
    assert got.keys() == robots.keys()
    assert all(abs(got[k] - robots[k]) < TOL for k in got)
    got_f = as_dict(rep.fiducial_pairs, rep.fiducial_separation)
    assert got_f.keys() == fids.keys() and all(abs(got_f[k] - fids[k]) < TOL for k in got_f)
    assert as_dict(rep.gfa_pairs, rep.gfa_separation) == gfas == {}
    want_collided = np.zeros(n, dtype=bool)
    for pair in list(robots) + [(i, 0) for i, _ in fids]:
        want_collided[pair[0]] = True
    for _, j in robots:
        want_collided[j] = True
    assert np.array_equal(rep.collided, want_collided)
    # and every candidate pair's separation (not only the colliding ones) matches
    sep_r, sep_f, _, _ = model.pair_separations(alpha, beta)
    r = m.robots
    segs = [ref_beta_segment(r, k, alpha[k], beta[k], model.segment_length[k]) for k in range(n)]
    want = [ref_segment_distance(*segs[i], *segs[j]) - 4.0 for i, j in model.robot_pairs]
    assert np.abs(sep_r - want).max() < TOL
    fxy = m.fiducials.xy
    want = [ref_segment_distance(*segs[i], fxy[f], fxy[f]) - 3.5 for i, f in model.fiducial_pairs]
    assert np.abs(sep_f - want).max() < TOL


def test_random_configurations_with_reachable_gfa_segments():
    """The default chip edge is out of every robot's reach (see test_gfa_chip_edges); a segment
    moved to where the camera housing faces the robots is reachable: check those collisions too."""
    m = load_metrology("APO")
    model = CollisionModel(m, gfa_edge_distance=51.5, gfa_half_length=56.5, gfa_buffer=1.0)
    assert len(model.gfa_pairs) > 20
    rng = np.random.default_rng(4)
    alpha = rng.uniform(0, 360, model.n_robots)
    beta = rng.uniform(0, 40, model.n_robots)  # extended arms reach the housing
    rep = model.check(alpha, beta)
    robots, fids, gfas = ref_check(m, alpha, beta, model.buffers, 1.5, 1.0, gfa_edge=51.5, gfa_half=56.5)
    got = as_dict(rep.gfa_pairs, rep.gfa_separation)
    assert len(gfas) > 0 and got.keys() == gfas.keys()
    assert all(abs(got[k] - gfas[k]) < TOL for k in got)
    assert as_dict(rep.robot_pairs, rep.robot_separation).keys() == robots.keys()
    assert as_dict(rep.fiducial_pairs, rep.fiducial_separation).keys() == fids.keys()


def test_neighbour_lists_are_complete(apo):
    """A pair left out of the list cannot touch: its alpha axes are farther apart than both
    capsules can reach (reach = l_alpha + L + b from the alpha axis)."""
    reach = apo.robots.alpha_length + apo.segment_length + apo.buffers
    listed = np.zeros((apo.n_robots, apo.n_robots), dtype=bool)
    listed[tuple(apo.robot_pairs.T)] = True
    d = np.hypot(*(apo.alpha_axis[:, None] - apo.alpha_axis[None]).transpose(2, 0, 1))
    i, j = np.nonzero(np.triu(~listed, 1))
    assert (d[i, j] >= reach[i] + reach[j]).all()
    # second-ring neighbours (38.8 and 44.8 mm) are in: fully extended towards each other they touch
    assert (d[tuple(apo.robot_pairs.T)] > 40).any()


# --------------------------------------------------------------------------- GFAs and the folded state
def test_gfa_chip_edges(apo):
    segs = gfa_collision_segments(apo.metrology.gfas)
    g = apo.metrology.gfas
    for k in range(len(g.gfa_id)):
        mid = segs[k].mean(0)
        # the facing edge is the one at tangent y = -13.824 mm (+y points away from the wok centre)
        x, y, _ = wok_to_tangent(mid[0], mid[1], origin=g.origin[k], x_hat=g.x_hat[k], y_hat=g.y_hat[k])
        assert (x, y) == (pytest.approx(0.0, abs=1e-9), pytest.approx(-GFA_CHIP_HALF_WIDTH, abs=1e-9))
        assert np.hypot(*(segs[k][1] - segs[k][0])) == pytest.approx(27.648, abs=1e-9)
        assert np.hypot(*mid) < np.hypot(*g.origin[k])
    # Finding: no robot can reach the chip edge (>= 60 mm from every alpha axis).
    assert len(apo.gfa_pairs) == 0


@pytest.mark.parametrize("site", ["APO", "LCO"])
def test_folded_configuration_is_collision_free(site, request):
    model = request.getfixturevalue(site.lower())
    rep = model.check(0.0, 180.0)
    sep_r, sep_f, sep_g, valid = model.pair_separations(0.0, 180.0)
    assert valid.all() and rep.clean and len(sep_g) == 0
    # margins found (mm): APO robots 6.99, fiducials 12.12; LCO robots 7.30, fiducials 12.13
    assert sep_r.min() > 6.5 and sep_f.min() > 12.0


# --------------------------------------------------------------------------- one robot, many poses
def test_clearance_agrees_with_full_check(apo):
    rng = np.random.default_rng(8)
    n = apo.n_robots
    alpha = rng.uniform(0, 360, n)
    beta = rng.uniform(0, 180, n)
    for k in (0, 137, 250, 499):
        ca = rng.uniform(0, 360, 12)
        cb = rng.uniform(0, 180, 12)
        got = apo.clearance(alpha, beta, k, ca, cb)
        for c in range(12):
            a, b = alpha.copy(), beta.copy()
            a[k], b[k] = ca[c], cb[c]
            sr, sf, sg, _ = apo.pair_separations(a, b)
            mine = np.concatenate([sr[(apo.robot_pairs == k).any(1)], sf[apo.fiducial_pairs[:, 0] == k],
                                   sg[apo.gfa_pairs[:, 0] == k], [np.inf]])
            assert got[c] == pytest.approx(mine.min(), abs=TOL)
            assert apo.collides_with(alpha, beta, k, ca[c], cb[c]) == (mine.min() < 0)
    # clearance_each: every robot tried alone at its candidate pose
    ca, cb = rng.uniform(0, 360, n), rng.uniform(0, 180, n)
    each = apo.clearance_each(alpha, beta, ca, cb)
    for k in (3, 99, 311):
        assert each[k] == pytest.approx(apo.clearance(alpha, beta, k, ca[k], cb[k]), abs=TOL)
    assert apo.clearance(alpha, beta, 5, np.nan, 10.0) == -np.inf
    ca[[3, 99]] = np.nan, 0.0
    cb[99] = 190.0  # beta out of range
    each = apo.clearance_each(alpha, beta, ca, cb, robots=[99, 3, 311])
    assert each[0] == each[1] == -np.inf and np.isfinite(each[2])


# --------------------------------------------------------------------------- resolution
def _fibre_pose(model, k, point):
    """Commanded (alpha, beta) putting robot row k's metrology fibre on wok ``point``."""
    r = model.robots
    x, y, _ = wok_to_tangent(point[0], point[1], origin=r.origin[k], x_hat=r.x_hat[k], y_hat=r.y_hat[k],
                             offset=r.offset[k])
    f = r.fibers["metrology"][k]
    a, b, ok = tangent_to_positioner(x, y, alpha_length=r.alpha_length[k], fiber_x=f[0], fiber_y=f[1],
                                     alpha_offset=r.alpha_offset[k], beta_offset=r.beta_offset[k])
    assert ok
    return a, b


def _conflicting_design(model, n_pairs, seed):
    """Folded wok with ``n_pairs`` disjoint neighbour pairs reaching 12 mm towards each other
    (tips overlap by ~2.4 mm; folding either one clears the pair)."""
    rng = np.random.default_rng(seed)
    a = np.zeros(model.n_robots)
    b = np.full(model.n_robots, 180.0)
    used = np.zeros(model.n_robots, dtype=bool)
    pairs = []
    d = np.hypot(*(model.alpha_axis[model.robot_pairs[:, 1]] - model.alpha_axis[model.robot_pairs[:, 0]]).T)
    first_ring = model.robot_pairs[d < 22.5]
    for p in rng.permutation(len(first_ring)):
        i, j = first_ring[p]
        # keep pairs far from each other (no robot within 2 rings of a used one)
        near = np.hypot(*(model.alpha_axis - model.alpha_axis[i]).T) < 70
        if used[near].any():
            continue
        ci, cj = model.alpha_axis[i], model.alpha_axis[j]
        e = (cj - ci) / np.hypot(*(cj - ci))
        a[i], b[i] = _fibre_pose(model, i, ci + 12.0 * e)
        a[j], b[j] = _fibre_pose(model, j, cj - 12.0 * e)
        used[[i, j]] = True
        pairs.append((int(i), int(j)))
        if len(pairs) == n_pairs:
            break
    assert len(pairs) == n_pairs
    return a, b, pairs


def test_resolution_keeps_higher_priority(apo):
    a, b, pairs = _conflicting_design(apo, 8, seed=1)
    rep = apo.check(a, b)
    assert {tuple(p) for p in rep.robot_pairs.tolist()} == set(pairs)
    rng = np.random.default_rng(2)
    priority = rng.permutation(apo.n_robots).astype(float)
    res = apo.resolve(a, b, priority=priority)
    assert res.clean and apo.check(res.alpha, res.beta).clean
    pid = apo.robots.positioner_id
    for i, j in pairs:
        win, lose = (i, j) if priority[i] > priority[j] else (j, i)
        assert (res.alpha[win], res.beta[win]) == (a[win], b[win]) and not res.lost[win]
        assert (res.alpha[lose], res.beta[lose]) == (0.0, 180.0)
        assert res.moved[lose] and res.lost[lose]
        assert res.reason[lose] == Conflict.ROBOT and res.conflict_id[lose] == pid[win]
        assert res.conflict_index[lose] == win
    assert res.moved.sum() == len(pairs) == res.lost.sum()
    assert len(res.describe(apo.robots)) == len(pairs)


def test_resolution_tie_break_lower_positioner_id_wins(apo):
    a, b, pairs = _conflicting_design(apo, 5, seed=3)
    res = apo.resolve(a, b, priority=1.0)
    pid = apo.robots.positioner_id
    for i, j in pairs:
        win, lose = (i, j) if pid[i] < pid[j] else (j, i)
        assert res.moved[lose] and not res.moved[win]
    again = apo.resolve(a, b, priority=1.0)  # deterministic
    assert np.array_equal(again.alpha, res.alpha) and np.array_equal(again.reason, res.reason)


def test_resolution_assigned_outranks_priority(apo):
    a, b, pairs = _conflicting_design(apo, 3, seed=4)
    priority = np.zeros(apo.n_robots)
    assigned = np.ones(apo.n_robots, dtype=bool)
    for i, j in pairs:
        priority[i] = 10.0  # i has the higher priority but no target
        assigned[i] = False
    res = apo.resolve(a, b, priority=priority, assigned=assigned)
    assert res.clean
    for i, j in pairs:
        assert res.moved[i] and not res.lost[i]  # moved, but it had no target to lose
        assert not res.moved[j]


def _row_of_three(model):
    """Rows A, B, C of the first three robots (by row) in a line along wok +x, 22.4 mm apart."""
    ax = model.alpha_axis
    for start in range(model.n_robots):
        row = [start]
        for _ in range(2):
            d = np.hypot(*(ax - (ax[row[-1]] + np.array([22.4, 0.0]))).T)
            if d.min() > 0.5:
                break
            row.append(int(np.argmin(d)))
        if len(row) == 3:
            return row
    raise AssertionError("no row of three robots")


def _chain(model):
    """Folded wok with A, B, C in a row (wok +x): B's arm lies level above B, from its beta axis
    up-right of B back to the left; A's fibre comes within ~3 mm of its left end, C's within
    ~3 mm of its right end. A-B and B-C collide, A-C do not; folded B is clear of both."""
    A, B, C = _row_of_three(model)
    r, ax = model.robots, model.alpha_axis
    a = np.zeros(model.n_robots)
    b = np.full(model.n_robots, 180.0)
    # wok direction phi is tangent angle phi + 90 deg (x_hat = (0, -1), y_hat = (1, 0))
    a[B], b[B] = 137.0 - r.alpha_offset[B], 133.0 - r.beta_offset[B]
    a[A], b[A] = _fibre_pose(model, A, ax[B] + np.array([-13.0, 5.4]))
    a[C], b[C] = _fibre_pose(model, C, ax[B] + np.array([8.0, 5.4]))
    pairs = {tuple(p) for p in model.check(a, b).robot_pairs.tolist()}
    assert pairs == {tuple(sorted((A, B))), tuple(sorted((B, C)))}
    idx = np.arange(model.n_robots)
    assert model.check(np.where(idx == B, 0.0, a), np.where(idx == B, 180.0, b)).clean
    return A, B, C, a, b


@pytest.mark.parametrize("restore", [True, False])
def test_resolution_chain_moves_only_the_middle(apo, restore):
    """A > B > C; A-B and B-C collide, A-C do not: only B folds (C waits while B is losing)."""
    A, B, C, a, b = _chain(apo)
    priority = np.zeros(apo.n_robots)
    priority[[A, B, C]] = 3.0, 2.0, 1.0
    res = apo.resolve(a, b, priority=priority, restore=restore)
    assert res.clean
    assert np.flatnonzero(res.moved).tolist() == [B]
    assert res.reason[B] == Conflict.ROBOT and res.conflict_index[B] == A


@pytest.mark.parametrize("restore", [True, False])
def test_resolution_folded_loser_can_block_the_winner(apo, restore):
    """A (higher priority) reaches deep into B's patrol zone: B folds, but folded B still touches
    A's arm, so A must fold too and is reported against the folded robot B. The restore pass
    then gives B its target back (A, folded, is out of its way)."""
    A, B, _ = _row_of_three(apo)
    e = np.array([1.0, 0.0])
    a = np.zeros(apo.n_robots)
    b = np.full(apo.n_robots, 180.0)
    a[A], b[A] = _fibre_pose(apo, A, apo.alpha_axis[A] + 20.0 * e)
    a[B], b[B] = _fibre_pose(apo, B, apo.alpha_axis[B] - 12.0 * e)
    priority = np.zeros(apo.n_robots)
    priority[A] = 5.0
    res = apo.resolve(a, b, priority=priority, restore=restore)
    assert res.clean and res.moved[A] and res.moved[B] == (not restore)
    assert res.reason[A] == Conflict.FOLDED_ROBOT and res.conflict_index[A] == B
    if restore:
        assert (res.alpha[B], res.beta[B]) == (a[B], b[B]) and res.reason[B] == Conflict.NONE
    else:
        assert res.reason[B] == Conflict.ROBOT and res.conflict_index[B] == A


def test_resolution_random_designs_always_honest(apo, lco):
    """Random dense designs: the result is clean iff a fresh check is clean; kept robots are at their
    commanded pose, moved ones at fallback; every moved robot lost to a higher-ranked robot, a folded
    robot, a fiducial, a GFA or an invalid pose."""
    for model, seed in ((apo, 10), (lco, 11)):
        rng = np.random.default_rng(seed)
        n = model.n_robots
        a = rng.uniform(0, 360, n)
        b = rng.uniform(0, 180, n)
        a[rng.choice(n, 3, replace=False)] = np.nan
        priority = rng.integers(0, 4, n).astype(float)
        res = model.resolve(a, b, priority=priority)
        fresh = model.check(res.alpha, res.beta)
        assert res.clean == fresh.clean and res.clean
        kept = ~res.moved
        assert np.array_equal(res.alpha[kept], a[kept]) and np.array_equal(res.beta[kept], b[kept])
        assert (res.alpha[res.moved] == 0.0).all() and (res.beta[res.moved] == 180.0).all()
        rank = model.rank(priority)
        codes = res.reason[res.moved]
        assert (codes != Conflict.NONE).all()
        rob = res.moved & (res.reason == Conflict.ROBOT)
        assert (rank[res.conflict_index[rob]] < rank[rob]).all()  # lost only to a higher-ranked robot
        assert (res.reason[np.isnan(a)] == Conflict.INVALID_POSE).all()
        assert np.array_equal(res.lost, res.moved)  # everybody assigned, nothing unresolved
        refuse = model.resolve(a, b, priority=priority, mode="refuse")
        assert not refuse.clean and not refuse.moved.any()
        assert np.array_equal(refuse.alpha, a, equal_nan=True)
        before = model.check(a, b)
        assert np.array_equal(refuse.lost, before.collided | before.invalid)


def test_resolution_fiducial_conflict_reported(apo):
    d = np.hypot(*(apo.alpha_axis[:, None, :] - apo.fiducial_xy[None]).transpose(2, 0, 1))
    k, f = np.unravel_index(np.argmin(d), d.shape)
    a = np.zeros(apo.n_robots)
    b = np.full(apo.n_robots, 180.0)
    a[k], b[k] = _fibre_pose(apo, k, apo.fiducial_xy[f])  # metrology fibre onto the fiducial
    res = apo.resolve(a, b, priority=5.0)
    assert res.clean and res.moved[k] and res.reason[k] == Conflict.FIDUCIAL
    assert res.conflict_id[k] == apo.metrology.fiducials.fiducial_id[f]
    assert res.moved.sum() == 1


def test_unresolvable_fallback_is_reported_not_clean():
    m = load_metrology("APO")
    base = CollisionModel(m)
    i, j = _neighbours_with_zero_beta(base)
    d_ij = base.alpha_axis[j] - base.alpha_axis[i]
    th = math.atan2(d_ij[1], d_ij[0])
    fa = np.zeros(len(m.robots))
    fb = np.full(len(m.robots), 180.0)
    fa[i], fb[i] = _pose(m.robots, i, th, 0.0)  # fallback poses pointing at each other
    fa[j], fb[j] = _pose(m.robots, j, th + math.pi, 0.0)
    model = CollisionModel(m, fallback_alpha=fa, fallback_beta=fb)
    # a design where i and j are at fallback already, plus a conflict elsewhere
    res = model.resolve(fa, fb, priority=0.0)
    assert not res.clean and res.unresolved[i] and res.unresolved[j] and res.unresolved.sum() == 2
    assert res.reason[i] == res.reason[j] == Conflict.FOLDED_ROBOT
    assert res.conflict_index[i] == j and res.conflict_index[j] == i
    assert res.lost[i] and res.lost[j] and not res.moved.any()
    # i starts elsewhere; j's fallback arm reaches over i's beta axis, so i must fold onto its
    # fallback, which points at j: still reported, never clean
    a, b = fa.copy(), fb.copy()
    a[i], b[i] = _pose(m.robots, i, th, 30.0)
    assert model.check(a, b).robot_pairs.tolist() == [[min(i, j), max(i, j)]]
    res = model.resolve(a, b, priority=0.0)
    assert not res.clean and res.unresolved[[i, j]].all() and res.unresolved.sum() == 2
    assert res.moved[i] and res.reason[i] == Conflict.FOLDED_ROBOT


def test_resolution_rejects_bad_arguments(apo):
    with pytest.raises(InputError):
        apo.resolve(0.0, 180.0, mode="maybe")
    with pytest.raises(InputError):
        apo.resolve(0.0, 180.0, priority=np.full(apo.n_robots, np.nan))
    with pytest.raises(InputError):
        apo.resolve(0.0, 180.0, assigned=np.ones(3, dtype=bool))
