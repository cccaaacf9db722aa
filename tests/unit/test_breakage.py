"""Breakage physics without LAMMPS: strength, criterion, replacement planning. Values are
checked against independent numbers (a root found numerically, hand arithmetic written
out, limit cases), not against the code's own formula."""
import numpy as np
import pytest
from scipy import optimize, stats
from scipy.special import gamma

from pycrush.breakage.criterion import RussellWood, hertz_contact_radius, limit_force, worst_per_particle
from pycrush.breakage.replacement import contract_fragments, plan_replacement, ramp_radius
from pycrush.breakage.strength import particle_strengths, size_strength
from pycrush.fragments import study_configuration
from pycrush.mechanics import effective_modulus, effective_radius
from pycrush.state import WALL_BOTTOM, WALL_SIDE, ContactTable, ParticleState, contact_ends

E_QUARTZ = effective_modulus(94.5e9, 0.08)


def test_size_law_by_hand():
    assert size_strength(3e-3, 3e9, 3e-3, 10) == 3e9
    # (6/3)^(-3/10) = 2^-0.3 = 0.81225239635...
    assert size_strength(6e-3, 3e9, 3e-3, 10) == pytest.approx(2436.757189e6, rel=1e-9)


def test_limit_force_is_the_root_of_force_equals_strength_times_hertz_area():
    r_star = 1.5e-3                          # a 3 mm grain on a plate
    root = optimize.brentq(lambda f: f - 3e9 * np.pi * hertz_contact_radius(f, r_star, E_QUARTZ) ** 2,
                           1.0, 1e5, xtol=1e-12)
    assert limit_force(3e9, r_star, E_QUARTZ) == pytest.approx(root, rel=1e-9)
    # the documented numbers (docs/breakage.md): 469 N for quartz, 57.7 kN with DEM moduli
    assert root == pytest.approx(469.0, abs=0.5)
    assert limit_force(3e9, r_star, effective_modulus(7.8e9, 0.3)) == pytest.approx(57.7e3, rel=2e-3)


def test_effective_radius_limit_cases():
    r = np.full(4, 1e-3)
    rs = effective_radius(r, np.array([1e-3, 3e-3, np.inf, -10e-3]))
    # equal spheres: R/2; 1 and 3 mm: 3/4 mm; a flat plate: R; inside a 10 mm cylinder: 10/9 R
    assert rs == pytest.approx([0.5e-3, 0.75e-3, 1e-3, 1e-3 * 10 / 9], rel=1e-12)


def _scene():
    """Particle 1 (r 1 mm) on the bottom plate and against particle 2 (r 1 mm, a fragment of
    7); particle 3 (r 0.1 mm, below d_limit) on the plate; particle 4 (r 1 mm) against the
    side wall (Rc 20 mm)."""
    n = 4
    p = ParticleState(id=np.arange(1, 5), position=np.zeros((n, 3)), velocity=np.zeros((n, 3)),
                      omega=np.zeros((n, 3)), radius=np.array([1e-3, 1e-3, 0.1e-3, 1e-3]),
                      mass=np.ones(n), generation=np.zeros(n, np.int64),
                      parent=np.array([0, 7, 0, 0]), strength=np.full(n, 3e9),
                      growing=np.zeros(n, np.int64))
    f_plate = limit_force(3e9, 1e-3, E_QUARTZ)      # grain 1 on the plate at its limit
    c = ContactTable(id1=np.array([1, 1, 3, 4]), id2=np.array([2, WALL_BOTTOM, WALL_BOTTOM, WALL_SIDE]),
                     normal_force=np.array([0.1, 1.01, 5.0, 0.5]) * f_plate,
                     normal=np.tile([0, 0, 1.0], (4, 1)), point=np.zeros((4, 3)))
    return p, c, f_plate


def test_contact_ends_see_each_contact_from_both_sides():
    p, c, _ = _scene()
    ends = contact_ends(c, p, {WALL_BOTTOM: np.inf, WALL_SIDE: -20e-3})
    # 1 pair contact x 2 ends + 3 wall contacts
    assert len(ends) == 5
    assert list(ends.pid) == [1, 2, 1, 3, 4]
    assert list(ends.other) == [2, 1, WALL_BOTTOM, WALL_BOTTOM, WALL_SIDE]
    assert list(ends.parent) == [0, 7, 0, 0, 0] and list(ends.parent_other) == [7, 0, 0, 0, 0]
    assert ends.r_other[-1] == -20e-3 and ends.r_other[-2] == np.inf and ends.r_other[0] == 1e-3


@pytest.mark.parametrize("area_radius", ["contact", "particle"])
def test_assess_picks_the_worst_contact_and_respects_limits(area_radius):
    p, c, f_plate = _scene()
    crit = RussellWood(E_QUARTZ, d_limit=0.5e-3, area_radius=area_radius)
    ends = contact_ends(c, p, {WALL_BOTTOM: np.inf, WALL_SIDE: -20e-3})
    a = crit.assess(ends)
    assert list(a.id) == [1, 2, 3, 4]
    # grain 1: its plate contact at 1.01 F_lim (the pair contact is 0.1 F_plate; with R* = R/2
    # its limit is a quarter, ratio 0.4 < 1.01)
    assert a.ratio[0] == pytest.approx(1.01) and a.other[0] == WALL_BOTTOM
    assert a.ratio[1] == pytest.approx(0.4 if area_radius == "contact" else 0.1)
    # grain 4 against the concave side wall: R* = 20/19 R with "contact", limit (20/19)^2 larger
    assert a.ratio[3] == pytest.approx(0.5 / (20 / 19) ** 2 if area_radius == "contact" else 0.5)
    assert list(a.breaking) == [True, False, False, False]    # 3 is below d_limit
    ends.growing[:] = 1
    assert not crit.assess(ends).breaking.any()
    # contacts a caller ignores do not count in F_max
    ends.growing[:] = 0
    assert not crit.assess(ends, ignore=ends.other == WALL_BOTTOM).breaking[0]


@pytest.mark.parametrize("area_radius", ["contact", "particle"])
def test_force_floor_is_below_every_limit_of_a_breakable_particle(area_radius):
    p, c, _ = _scene()
    crit = RussellWood(E_QUARTZ, d_limit=0.5e-3, area_radius=area_radius)
    floor = crit.force_floor(p)
    ends = contact_ends(c, p, {WALL_BOTTOM: np.inf, WALL_SIDE: -20e-3})
    a = crit.assess(ends)
    assert np.all(floor <= a.force_limit[a.eligible] * (1 + 1e-12))
    # particle convention: the floor is the smallest breakable grain's plate limit (1 mm here)
    if area_radius == "particle":
        assert floor == pytest.approx(limit_force(3e9, 1e-3, E_QUARTZ), rel=1e-12)


def test_worst_per_particle():
    rows = worst_per_particle(np.array([3, 1, 3, 1, 2]), np.array([0.5, 0.2, 0.9, 0.1, 0.3]))
    assert list(rows) == [1, 4, 2]


def _worst_by_sort(pid, ratio):
    order = np.lexsort((ratio, pid))
    return order[np.r_[pid[order][1:] != pid[order][:-1], True]]


@pytest.mark.parametrize("ids", ["dense", "sparse"])
def test_worst_per_particle_is_the_sort_by_id_and_ratio(ids):
    """The id-indexed maxima pick the rows the sort picks: the largest ratio, the last row
    of equal ones (ratios rounded to make ties common), with ids spread thinly (the sort's
    path) and with a NaN ratio (sorted last, so it is that particle's row)."""
    rng = np.random.default_rng(5)
    n = 20000
    pid = rng.integers(1, 3000, n) * (1 if ids == "dense" else 10**9)
    for ratio in (rng.random(n), np.round(rng.random(n), 1), np.zeros(n)):
        assert np.array_equal(worst_per_particle(pid, ratio), _worst_by_sort(pid, ratio))
    ratio = rng.random(n)
    ratio[7] = np.nan
    rows = worst_per_particle(pid, ratio)
    assert np.array_equal(rows, _worst_by_sort(pid, ratio)) and 7 in rows
    assert len(worst_per_particle(np.zeros(0, np.int64), np.zeros(0))) == 0


def test_weibull_option_reproduces_its_distribution():
    rng = np.random.default_rng(11)
    d = np.full(20000, 3e-3)
    s = particle_strengths(d, 3e9, 3e-3, 10, "weibull", rng)
    scale = 3e9 / gamma(1 + 1 / 10)
    ks = stats.kstest(s, stats.weibull_min(10, scale=scale).cdf)
    assert ks.pvalue > 0.01
    assert s.mean() == pytest.approx(3e9, rel=0.01)        # the mean follows the size law
    wrong = stats.kstest(s, stats.weibull_min(5, scale=scale).cdf)
    assert wrong.pvalue < 1e-6                               # and the test can tell m apart
    assert np.all(particle_strengths(d[:3], 3e9, 3e-3, 10) == 3e9)


def test_replacement_conserves_mass_momentum_and_fits_inside():
    rng = np.random.default_rng(2)
    cfg = study_configuration(21)
    n = 50
    pos = rng.normal(size=(n, 3))
    r = rng.uniform(1e-3, 2e-3, n)
    mass = 2650 * 4 / 3 * np.pi * r ** 3 * (1 + 1e-3 * rng.normal(size=n))
    vel = rng.normal(size=(n, 3))
    plan = plan_replacement(cfg, np.arange(10, 10 + n), pos, r, mass, vel, np.zeros((n, 3)),
                            np.zeros(n, np.int64), 1000, rng)
    per_parent = plan.mass.reshape(n, 21).sum(axis=1)
    assert np.max(np.abs(per_parent - mass) / mass) < 1e-14
    mom = (plan.mass[:, None] * plan.velocity).reshape(n, 21, 3).sum(axis=1)
    assert np.allclose(mom, mass[:, None] * vel, rtol=1e-13, atol=0)
    v_final = (plan.radius_final ** 3).reshape(n, 21).sum(axis=1)
    assert np.allclose(v_final, r ** 3, rtol=1e-13)         # the parent's volume again
    assert list(plan.ids[:3]) == [1000, 1001, 1002] and np.all(plan.generation == 1)
    assert np.all(plan.parent_of[:21] == 10)
    c = plan.position.reshape(n, 21, 3) - pos[:, None]
    reach = np.linalg.norm(c, axis=-1) + plan.radius_start.reshape(n, 21)
    assert np.all(reach <= r[:, None] * (1 + 1e-12))        # inscribed: inside the parent


def test_ramp_is_linear_and_stops_at_final():
    assert ramp_radius(1.0, 1.4, [0, 50, 100, 200], 100) == pytest.approx([1.0, 1.2, 1.4, 1.4])


class _Walls:
    """A cylinder container at fixed positions (what Cylinder reads from an engine)."""
    def __init__(self, radius, z_bottom, z_top):
        self.pos = dict(side=radius, bottom=z_bottom, top=z_top)

    def wall_position(self, name):
        return self.pos[name]


def test_fragments_of_a_parent_in_a_wall_are_contracted_inside():
    from pycrush.protocols.container import Cylinder
    # parents of radius 1 mm: pressed 0.1 mm into the side wall (R 10 mm) and the bottom plate;
    # squeezed 0.15 mm by both plates (gap 1.7 mm); free
    cfg = study_configuration(45)
    rng = np.random.default_rng(0)
    centres = np.array([[8.9e-3 * np.cos(0.3), 8.9e-3 * np.sin(0.3), 0.9e-3],
                        [0.0, 0.0, 0.85e-3], [3e-3, 0.0, 5e-3]])
    plan = plan_replacement(cfg, [1, 2, 3], centres, [1e-3] * 3, [1e-5] * 3, np.zeros((3, 3)),
                            np.zeros((3, 3)), [0, 0, 0], 100, rng)
    before = plan.position.copy(), plan.radius_start.copy()
    box = Cylinder(_Walls(10e-3, 0.0, 1.7e-3))
    new, k = box.fit_inside(centres[:2], [1e-3] * 2)
    free, k_free = Cylinder(_Walls(10e-3, 0.0, 20e-3)).fit_inside(centres[2:], [1e-3])
    new, k = np.vstack([new, free]), np.r_[k, k_free]
    assert k[2] == 1.0 and np.array_equal(new[2], centres[2])
    # squeezed between the plates: the largest sphere in a 1.7 mm gap has R' = 0.85 mm
    assert k[0] < 1.0 and k[1] == pytest.approx(0.85)
    moved = contract_fragments(plan, centres, new, k)
    x, r = plan.position, plan.radius_start
    z_tops = np.where(plan.parent_of == 3, 20e-3, 1.7e-3)
    assert np.all(np.hypot(x[:, 0], x[:, 1]) + r <= 10e-3 * (1 + 1e-12))
    assert np.all(x[:, 2] - r >= -1e-15) and np.all(x[:, 2] + r <= z_tops + 1e-15)
    for pid, c in zip((1, 2, 3), centres):
        sel = plan.parent_of == pid
        xs, rs = x[sel], r[sel]
        d = np.linalg.norm(xs[:, None] - xs[None], axis=2) + np.eye(len(rs))
        assert np.all(d >= (rs[:, None] + rs[None]) * (1 - 1e-9))   # no new overlap
        assert np.all(np.linalg.norm(xs - c, axis=1) + rs <= 1e-3 * (1 + 1e-9))
    assert np.array_equal(moved, plan.parent_of != 3)
    assert np.array_equal(x[plan.parent_of == 3], before[0][plan.parent_of == 3])
    assert np.allclose(plan.radius_final, before[1] * cfg.expansion_factor)   # masses unchanged


def test_contact_stiffness_is_the_derivative_of_the_hertz_force():
    """k_n = dF/d(overlap) of F = 4/3 E* sqrt(R*) overlap^1.5, summed over each particle's
    contacts (a pair counts for both, a wall with R* = R); contacts of unknown ids are left out."""
    from pycrush.breakage.hold import contact_stiffness
    es, r1, r2 = 4.3e9, 1.0e-3, 0.5e-3

    def hertz(r_star, overlap):
        return 4.0 / 3.0 * es * np.sqrt(r_star) * overlap ** 1.5

    rs12 = r1 * r2 / (r1 + r2)
    f12, fw = hertz(rs12, 2e-5), hertz(r1, 3e-5)
    h = 1e-10
    k12 = (hertz(rs12, 2e-5 + h) - hertz(rs12, 2e-5 - h)) / (2 * h)
    kw = (hertz(r1, 3e-5 + h) - hertz(r1, 3e-5 - h)) / (2 * h)
    c = ContactTable(np.array([1, 1, 7]), np.array([2, WALL_BOTTOM, 2]), np.array([f12, fw, 50.0]),
                     np.zeros((3, 3)), np.zeros((3, 3)))
    k = contact_stiffness(np.array([1, 2]), np.array([r1, r2]), c, es)
    assert k == pytest.approx([k12 + kw, k12], rel=1e-6)


def test_stable_masses_bound_the_stiffest_mode():
    """Masses rise exactly to 2 rot k dt^2 / (omega dt)^2 where that is larger, never fall;
    the rotation of a Mindlin sphere is the stiffer mode (2.5 x 2 (1 - nu) / (2 - nu))."""
    from pycrush.breakage.hold import rotation_factor, stable_masses
    assert rotation_factor(0.3) == pytest.approx(2.5 * 1.4 / 1.7)
    assert rotation_factor(0.9) == 1.0
    m = stable_masses(np.array([1e-5, 1e-3]), np.array([1e7, 1e7]), 1e-6, 2.0, omega_dt=0.8)
    assert m[0] == pytest.approx(2 * 2.0 * 1e7 * 1e-12 / 0.64)
    assert m[1] == 1e-3
    omega = np.sqrt(2 * 2.0 * 1e7 / m)
    assert omega[0] * 1e-6 == pytest.approx(0.8) and omega[1] * 1e-6 < 0.8


def test_a_mass_change_adds_no_kinetic_energy():
    """motion_after_mass_change: a mass that rises keeps each particle's momentum and angular
    momentum (LAMMPS' inertia 0.4 m r^2 follows the mass), one that falls keeps velocity and
    spin; the kinetic energy, translational + rotational, never rises, and falls by exactly
    the mass ratio where the mass rises."""
    from pycrush.breakage.hold import motion_after_mass_change
    rng = np.random.default_rng(3)
    n, r = 6, np.full(6, 1e-4)
    v, w = rng.normal(0, 1.0, (n, 3)), rng.normal(0, 1e4, (n, 3))
    m0 = np.full(n, 1e-8)
    m1 = m0 * np.array([30.0, 2.0, 1.0, 0.5, 0.1, 1e3])

    def energy(m, v, w):
        return 0.5 * m * (v ** 2).sum(1) + 0.5 * 0.4 * m * r ** 2 * (w ** 2).sum(1)

    v1, w1 = motion_after_mass_change(v, w, m0, m1)
    rise, fall = m1 > m0, m1 < m0
    assert np.allclose((m1 * v1.T).T[rise], (m0 * v.T).T[rise], rtol=1e-13)          # momentum
    assert np.allclose((m1 * w1.T).T[rise], (m0 * w.T).T[rise], rtol=1e-13)          # spin
    assert np.array_equal(v1[fall], v[fall]) and np.array_equal(w1[fall], w[fall])
    e0, e1 = energy(m0, v, w), energy(m1, v1, w1)
    assert np.all(e1 <= e0 * (1 + 1e-13))
    assert e1[rise] == pytest.approx((e0 * m0 / m1)[rise], rel=1e-12)
    assert e1[fall] == pytest.approx((e0 * m1 / m0)[fall], rel=1e-12)


def _spinning_growth(keep: bool, engine=None):
    """Three free spheres spinning at 1,000 rad/s grown 4x in radius over 100 steps (runs of
    10), with keep_angular_momentum after every run or without; returns (angular momentum,
    rotational energy) before and after, per sphere."""
    from pycrush.breakage.hold import keep_angular_momentum
    from pycrush.engine.fake import FakeEngine
    e = engine or FakeEngine(box=1.0)
    ids, r0, dt = np.array([1, 2, 3]), np.array([1e-4, 2e-4, 3e-4]), 1e-7
    e.create_particles(ids, np.array([[0, 0, 0], [5e-3, 0, 0], [0, 5e-3, 0]]), radius=r0,
                       mass=2650 * 4 / 3 * np.pi * (4 * r0) ** 3)
    e.set_per_atom(ids, omega=np.array([[1e3, 0, 0], [0, -1e3, 0], [3e2, 4e2, 0]]))
    e.set_timestep(dt)

    def state():
        p = e.particles()
        inertia = 0.4 * p.mass * p.radius ** 2
        return inertia[:, None] * p.omega, 0.5 * inertia * (p.omega ** 2).sum(1)
    before = state()
    batch = dict(ids=ids, hold_t1=e.time + 100 * dt, r_spin=r0.copy(), ramp_done=False)
    e.start_growth(ids, 4 * r0, 100 * dt)
    for _ in range(12):
        e.run(10)
        if keep:
            keep_angular_momentum(e, [batch], e.time)
    assert e.particles().radius == pytest.approx(4 * r0, rel=1e-9)
    return before, state()


def test_growth_keeps_the_angular_momentum_of_spinning_fragments():
    """A radius ramp keeps the spin, so a sphere grown 4x had 16x its angular momentum and
    rotational energy (the fake engine, like LAMMPS' fix adapt, leaves omega alone); with
    keep_angular_momentum after every run the angular momentum stays, to round-off, and the
    rotational energy falls 16x (as a sphere's that conserves it while its inertia rises)."""
    (l0, e0), (l1, e1) = _spinning_growth(keep=False)
    assert l1 == pytest.approx(16 * l0, rel=1e-9) and e1 == pytest.approx(16 * e0, rel=1e-9)
    (l0, e0), (l1, e1) = _spinning_growth(keep=True)
    assert l1 == pytest.approx(l0, rel=1e-12, abs=0)
    assert e1 == pytest.approx(e0 / 16, rel=1e-9)
    assert _spinning_growth(keep=True)[1][1] == pytest.approx(e1, rel=1e-12)   # (a repeat: the same)


def test_fragments_of_a_parent_pressed_into_neighbours_start_clear_of_them():
    """Two loaded parents (R 1 mm) 1.6 mm apart (overlap 0.4 mm, as the softened contact
    gives at the criterion's forces) and a third grain pressing the first by 0.25 mm: the
    45-fragment patterns contracted by clear_of_neighbours touch no other particle, while
    the patterns as placed reach 0.3 mm deep into them; a free parent is left as it is."""
    from pycrush.breakage.replacement import clear_of_neighbours
    cfg = study_configuration(45)
    centres = np.array([[0.0, 0.0, 0.0], [1.6e-3, 0.0, 0.0], [0.0, 1.75e-3, 0.0], [9e-3, 9e-3, 9e-3]])
    radii = np.full(4, 1e-3)
    ids = np.array([1, 2, 3, 4])
    breaking = [0, 1, 3]                   # 1 and 2 break together, 3 stays, 4 is free
    plan = plan_replacement(cfg, ids[breaking], centres[breaking], radii[breaking], [1e-5] * 3,
                            np.zeros((3, 3)), np.zeros((3, 3)), [0, 0, 0], 100,
                            np.random.default_rng(2))

    def deepest(x, r, parent_of):
        """Largest overlap of a fragment with a particle other than its own parent."""
        worst = 0.0
        for j in range(4):
            other = parent_of != ids[j]
            gap = np.linalg.norm(x[other] - centres[j], axis=1) - r[other] - radii[j]
            worst = max(worst, -gap.min())
        return worst

    assert deepest(plan.position, plan.radius_start, plan.parent_of) > 0.25e-3
    before = plan.position.copy(), plan.radius_start.copy()
    k = clear_of_neighbours(centres[breaking], ids[breaking], radii[breaking], ids, centres, radii)
    assert k == pytest.approx([0.6, 0.6, 1.0])
    contract_fragments(plan, centres[breaking], centres[breaking], k)
    assert deepest(plan.position, plan.radius_start, plan.parent_of) <= 1e-15
    free = plan.parent_of == 4                                # the free parent's pattern as placed
    assert np.array_equal(plan.position[free], before[0][free])
    assert np.array_equal(plan.radius_start[free], before[1][free])


def _start_sphere(centre, radius, others_x, others_r, walls=(30e-3, 0.0, 30e-3)):
    """The fragments' start sphere of one parent (id 1) as the hook finds it: the container's
    fit, contracted clear of the others (ids 2, 3, ...), then the largest clear sphere."""
    from pycrush.breakage.replacement import clear_of_neighbours, largest_clear_sphere
    from pycrush.protocols.container import Cylinder
    box = Cylinder(_Walls(*walls))
    ids = np.arange(1, len(others_r) + 2)
    x = np.vstack([centre, others_x])
    r = np.r_[radius, others_r]
    c, k = box.fit_inside([centre], [radius])
    k0 = np.minimum(k, clear_of_neighbours(c, [1], [radius], ids, x, r))
    c1, k1 = largest_clear_sphere([centre], [1], [radius], c, k0, ids, x, r, box.clearance())
    return k0[0], c1[0], k1[0], box


def test_a_parent_engulfed_by_a_large_grain_gets_the_room_left_inside_it():
    """The paper-scale case (twenty-second session): a 354 um parent whose centre lies 28 um
    inside a 2.34 mm grain. Contracting about its centre gave the floor (k = 1e-3, fragments
    at 1/1,100 of their size); the largest sphere inside the parent clear of the grain lies on
    the line of centres, R' = (R + gap) / 2 with gap = d - r_big = -28 um: k = 0.4605."""
    R, big = 353.6e-6, 2340e-6
    d = big - 28e-6
    k0, c, k, _ = _start_sphere(np.array([15e-3, 0.0, 10e-3]), R,
                                np.array([[15e-3 - d, 0.0, 10e-3]]), [big])
    assert k0 == pytest.approx(1e-3)                       # the old start: the floor
    assert k == pytest.approx((R + d - big) / (2 * R), rel=1e-3)
    assert c[0] - 15e-3 == pytest.approx(0.5 * (R - (d - big)), rel=1e-3)   # away from the grain
    assert np.linalg.norm(c - [15e-3 - d, 0, 10e-3]) - big >= k * R * (1 - 1e-9)   # clear of it
    assert np.linalg.norm(c - [15e-3, 0, 10e-3]) + k * R <= R * (1 + 1e-9)         # in the parent


def test_the_largest_clear_sphere_between_neighbours_matches_geometry():
    """Exact cases: a parent (R 1 mm) with one neighbour of its size 0.6 R deep (contracted
    about its centre: 0.4 R) moves 0.3 R away from it and keeps 0.7 R (on the line of
    centres: (R + gap) / 2); squeezed equally from both sides, 0.6 R each, the room is off
    the axis, where the neighbours' spheres curve away: at y from the axis sqrt(1.4^2 + y^2)
    - 1 = 1 - y (mm) gives y = 0.51 R and 0.49 R. Parents with half their radius or more
    (0.2 R into a neighbour: 0.8 R) and free parents are not searched."""
    R = 1e-3
    x0 = np.array([10e-3, 0.0, 10e-3])
    pair = np.array([x0 - [1.4e-3, 0, 0], x0 + [1.4e-3, 0, 0]])
    k0, c, k, _ = _start_sphere(x0, R, pair[:1], [R])
    assert k0 == pytest.approx(0.4) and k == pytest.approx(0.7, rel=1e-4)
    assert c - x0 == pytest.approx([0.3 * R, 0, 0], abs=1e-4 * R)
    k0, c, k, _ = _start_sphere(x0, R, pair, [R, R])
    assert k0 == pytest.approx(0.4) and k == pytest.approx(0.49, rel=1e-4)
    assert abs(c[0] - x0[0]) < 1e-3 * R and np.linalg.norm(c - x0) == pytest.approx(0.51 * R, rel=2e-3)
    k0, c, k, _ = _start_sphere(x0, R, np.array([x0 - [1.8e-3, 0, 0]]), [R])
    assert k0 == pytest.approx(0.8) and k == k0 and np.array_equal(c, x0)
    k0, c, k, _ = _start_sphere(x0, R, np.array([x0 + [5e-3, 0, 0]]), [R])
    assert k0 == 1.0 and k == 1.0 and np.array_equal(c, x0)


def test_the_largest_clear_sphere_respects_the_walls():
    """A parent 0.1 R into the bottom plate with a neighbour pressing 0.6 R deep from above
    (contraction about the fitted centre: 0.35 R; on the axis between plate and neighbour
    0.65 R; off it more, where the neighbour curves away): the search agrees with an
    independent constrained optimisation, and the fragments placed by it are in neither the
    plate nor the neighbour."""
    R = 1e-3
    x0 = np.array([0.0, 0.0, 0.9e-3])
    above = np.array([x0 + [0, 0, 1.4e-3]])
    k0, c, k, box = _start_sphere(x0, R, above, [R], walls=(30e-3, 0.0, 30e-3))
    # independently: max rho over (centre, rho) with the three constraints smooth (SLSQP)
    cons = [dict(type="ineq", fun=lambda v: v[2] - v[3]),
            dict(type="ineq", fun=lambda v: R - np.linalg.norm(v[:3] - x0) - v[3]),
            dict(type="ineq", fun=lambda v: np.linalg.norm(v[:3] - above[0]) - R - v[3])]
    ref = optimize.minimize(lambda v: -v[3], np.r_[x0 + [1e-4, 0, 0], 0.5 * R],
                            constraints=cons, method="SLSQP", options=dict(ftol=1e-14))
    assert ref.success and 0.65 * R < ref.x[3] < R               # more than the on-axis 0.65 R
    assert k0 == pytest.approx(0.35) and k * R == pytest.approx(ref.x[3], rel=1e-4)
    room = k * R
    assert box.clearance()(c[None])[0] >= room * (1 - 1e-9)
    assert np.linalg.norm(c - above[0]) - R >= room * (1 - 1e-9)
    assert np.linalg.norm(c - x0) + room <= R * (1 + 1e-9)
    cfg = study_configuration(45)
    plan = plan_replacement(cfg, [1], [x0], [R], [1e-5], np.zeros((1, 3)), np.zeros((1, 3)),
                            [0], 100, np.random.default_rng(3))
    contract_fragments(plan, [x0], c[None], [k])
    x, r = plan.position, plan.radius_start
    assert np.all(x[:, 2] - r >= -1e-15)                                      # not in the plate
    assert np.all(np.linalg.norm(x - above[0], axis=1) - r - R >= -1e-15)     # nor in the grain
