"""Path metrics against OMPL's own PathGeometric, the notes' validation vectors, and their invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hrieval.errors import HrievalError
from hrieval.metrics import (
    PathMetrics,
    evaluate_path,
    pairwise_distance,
    path_length,
    smoothness,
    tcp_length,
)

# --- OMPL as the reference ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ompl_path_factory():
    """Build ``og.PathGeometric`` objects from (N, dof) arrays in an unbounded-enough RealVectorStateSpace."""
    ou = pytest.importorskip("ompl.util")
    ob = pytest.importorskip("ompl.base")
    og = pytest.importorskip("ompl.geometric")
    ou.setLogLevel(ou.LOG_WARN)
    spaces = {}

    def space_information(dof: int):
        if dof not in spaces:
            space = ob.RealVectorStateSpace(dof)
            bounds = ob.RealVectorBounds(dof)
            bounds.setLow(-100.0)
            bounds.setHigh(100.0)
            space.setBounds(bounds)
            si = ob.SpaceInformation(space)
            si.setStateValidityChecker(lambda s: True)
            si.setup()
            spaces[dof] = (space, si)
        return spaces[dof]

    def make(q: np.ndarray):
        space, si = space_information(q.shape[1])
        path = og.PathGeometric(si)
        for row in q:
            state = si.allocState()
            for j, value in enumerate(row):
                state[j] = float(value)
            path.append(state)  # append copies; the Python wrapper owns (and frees) ``state``
        return path

    return make


def _path_array(path, dof: int) -> np.ndarray:
    return np.array([[path.getState(i)[j] for j in range(dof)] for i in range(path.getStateCount())])


@pytest.mark.parametrize("dof", [2, 6])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 30, 120])
def test_matches_ompl_on_random_paths(ompl_path_factory, dof, n):
    rng = np.random.default_rng(1000 * dof + n)
    q = rng.uniform(-np.pi, np.pi, size=(n, dof))
    path = ompl_path_factory(q)
    assert path.getStateCount() == n
    assert path_length(q) == pytest.approx(path.length(), abs=1e-9, rel=0)
    assert smoothness(q, variant="ompl") == pytest.approx(path.smoothness(), abs=1e-9, rel=0)


@pytest.mark.parametrize("dof", [2, 6])
def test_matches_ompl_on_interpolated_paths(ompl_path_factory, dof):
    """OMPL's own interpolation makes nearly collinear triples (cos θ ≈ −1): the delicate case."""
    rng = np.random.default_rng(dof)
    knots = rng.uniform(-2.0, 2.0, size=(4, dof))
    path = ompl_path_factory(knots)
    path.interpolate(100)
    q = _path_array(path, dof)
    assert q.shape == (100, dof)
    assert path_length(q) == pytest.approx(path.length(), abs=1e-9, rel=0)
    assert smoothness(q, variant="ompl") == pytest.approx(path.smoothness(), abs=1e-9, rel=0)
    # the densified path turns only at the knots, so its smoothness is positive and well above rounding
    assert path.smoothness() > 1e-3


def test_matches_ompl_with_duplicated_waypoints(ompl_path_factory):
    """Zero-length segments: OMPL's 0/0 = NaN fails −1 < cos θ < 1 and the term is skipped; so is ours."""
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 3.0]])
    path = ompl_path_factory(q)
    assert path_length(q) == pytest.approx(path.length(), abs=1e-12)
    assert smoothness(q, variant="ompl") == pytest.approx(path.smoothness(), abs=1e-12)
    # every one of the four triples has a zero-length segment, so no turn is counted at all
    assert smoothness(q, variant="ompl") == 0.0
    assert smoothness(q, variant="moveit") == 0.0
    assert path_length(q) == pytest.approx(2.0 + math.sqrt(5.0), abs=1e-12)


# --- validation vectors of docs/metrics.md §3 ------------------------------------------------------------

# path, len_L2, len_L1, OMPL smooth_L2, MoveIt smooth_L2, MoveIt smooth_L1, OMPL smooth_L1
VECTORS = [
    ([(0, 0), (1, 0), (1, 1)], 2.0, 2.0, 2.467401, 3.289868, 0.0, 0.0),
    ([(0, 0), (1, 0), (2, 1)], 2.414214, 3.0, 0.423339, 0.822467, 0.0, 0.0),
    ([(0, 0), (1, 0), (0.5, 0.5)], 1.707107, 2.0, 7.620104, 7.402203, 5.848654, 4.386491),
    ([(0, 0), (1, 0), (2, 0)], 2.0, 2.0, 0.0, 0.0, 0.0, 0.0),
    ([(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)], 4.0, 4.0, 7.402203, 5.921763, 0.0, 0.0),
]


@pytest.mark.parametrize(("points", "len_l2", "len_l1", "ompl_l2", "moveit_l2", "moveit_l1", "ompl_l1"), VECTORS)
def test_validation_vectors(points, len_l2, len_l1, ompl_l2, moveit_l2, moveit_l1, ompl_l1):
    q = np.array(points, dtype=float)
    tol = 5e-7  # the table is printed to 6 decimals
    assert path_length(q, distance="l2") == pytest.approx(len_l2, abs=tol)
    assert path_length(q, distance="l1") == pytest.approx(len_l1, abs=tol)
    assert smoothness(q, variant="ompl", distance="l2") == pytest.approx(ompl_l2, abs=tol)
    assert smoothness(q, variant="moveit", distance="l2") == pytest.approx(moveit_l2, abs=tol)
    assert smoothness(q, variant="moveit", distance="l1") == pytest.approx(moveit_l1, abs=tol)
    assert smoothness(q, variant="ompl", distance="l1") == pytest.approx(ompl_l1, abs=tol)
    assert smoothness(q) == smoothness(q, variant="moveit", distance="l2")  # the default (docs/metrics.md §1)


def test_validation_vectors_closed_forms():
    """The first row exactly: a 90° turn with unit segments, ompl (π/2)², moveit π²/3."""
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert smoothness(q, variant="ompl") == pytest.approx((math.pi / 2) ** 2, abs=1e-12)
    assert smoothness(q, variant="moveit") == pytest.approx(math.pi**2 / 3, abs=1e-12)


def _evaluate(q, clearance):
    n = len(q)
    return evaluate_path(
        np.asarray(q, dtype=float),
        clearance=clearance,
        tcp_xyz=np.zeros((n, 3)),
        valid=np.ones(n, dtype=bool),
        within_bounds=np.ones(n, dtype=bool),
    )


def test_clearance_checks_of_the_notes():
    q = [(0, 0), (1, 0), (1, 1)]
    moveit = _evaluate(q, [0.2, -0.01, 0.1])  # penetration counts 0 but still counts in N
    assert moveit.clearance_mean == pytest.approx(0.1, abs=1e-15)
    assert moveit.clearance_min == 0.0
    ompl = _evaluate(q, [0.2, 0.0, 0.1])
    assert ompl.clearance_mean == pytest.approx(0.1, abs=1e-15)
    assert _evaluate(q, [0.3, 0.2, 0.25]).clearance_min == pytest.approx(0.2)


# --- evaluate_path -------------------------------------------------------------------------------------


def test_evaluate_path_fields_and_correctness():
    q = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    tcp = np.array([[0.0, 0.0, 0.0], [0.3, 0.4, 0.0], [0.3, 0.4, 1.2]])
    ok = np.ones(3, dtype=bool)
    m = evaluate_path(q, clearance=[0.2, 0.1, 0.3], tcp_xyz=tcp, valid=ok, within_bounds=ok)
    assert m == PathMetrics(
        length=2.0,
        smoothness=pytest.approx(math.pi**2 / 3, abs=1e-12),
        clearance_mean=pytest.approx(0.2, abs=1e-15),
        clearance_min=0.1,
        tcp_length_m=pytest.approx(1.7, abs=1e-15),
        correct=True,
        waypoints=3,
        distance="l2",
        smoothness_variant="moveit",
    )
    bad = np.array([True, False, True])
    assert not evaluate_path(q, clearance=[1, 1, 1], tcp_xyz=tcp, valid=bad, within_bounds=ok).correct
    assert not evaluate_path(q, clearance=[1, 1, 1], tcp_xyz=tcp, valid=ok, within_bounds=bad).correct
    l1 = evaluate_path(
        q,
        clearance=[1, 1, 1],
        tcp_xyz=tcp,
        valid=ok,
        within_bounds=ok,
        distance="l1",
        smoothness_variant="ompl",
    )
    assert (l1.length, l1.smoothness, l1.distance, l1.smoothness_variant) == (2.0, 0.0, "l1", "ompl")


def test_evaluate_path_agrees_with_the_single_functions():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(25, 6))
    tcp = rng.normal(size=(25, 3))
    ok = np.ones(25, dtype=bool)
    for distance in ("l2", "l1"):
        for variant in ("moveit", "ompl"):
            m = evaluate_path(
                q,
                clearance=rng.uniform(-0.1, 0.5, 25),
                tcp_xyz=tcp,
                valid=ok,
                within_bounds=ok,
                distance=distance,
                smoothness_variant=variant,
            )
            assert m.length == pytest.approx(path_length(q, distance=distance), rel=1e-15)
            assert m.smoothness == pytest.approx(smoothness(q, variant=variant, distance=distance), rel=1e-15)
            assert m.tcp_length_m == pytest.approx(tcp_length(tcp), rel=1e-15)


def test_single_waypoint_path():
    m = evaluate_path(np.zeros((1, 6)), clearance=[0.4], tcp_xyz=np.zeros((1, 3)), valid=[True], within_bounds=[True])
    assert (m.length, m.smoothness, m.clearance_mean, m.clearance_min, m.tcp_length_m) == (
        0.0,
        0.0,
        0.4,
        0.4,
        0.0,
    )
    assert m.waypoints == 1


# --- boundary validation ---------------------------------------------------------------------------------


def test_shape_errors_state_received_and_expected_shapes():
    ok = np.ones(3, dtype=bool)
    q = np.zeros((3, 6))
    with pytest.raises(HrievalError, match=r"q has shape \(6,\); expected \(N, dof\)"):
        path_length(np.zeros(6))
    with pytest.raises(HrievalError, match=r"clearance has shape \(2,\); expected \(3,\)"):
        evaluate_path(q, clearance=[0, 0], tcp_xyz=np.zeros((3, 3)), valid=ok, within_bounds=ok)
    with pytest.raises(HrievalError, match=r"tcp_xyz has shape \(3, 2\); expected \(N, 3\)"):
        evaluate_path(q, clearance=[0, 0, 0], tcp_xyz=np.zeros((3, 2)), valid=ok, within_bounds=ok)
    with pytest.raises(HrievalError, match=r"tcp_xyz has shape \(4, 3\); expected \(3, 3\)"):
        evaluate_path(q, clearance=[0, 0, 0], tcp_xyz=np.zeros((4, 3)), valid=ok, within_bounds=ok)
    with pytest.raises(HrievalError, match=r"valid has dtype int64; expected bool of shape \(3,\)"):
        evaluate_path(q, clearance=[0, 0, 0], tcp_xyz=np.zeros((3, 3)), valid=[1, 1, 1], within_bounds=ok)
    with pytest.raises(HrievalError, match=r"within_bounds has shape \(2,\); expected \(3,\) bool"):
        evaluate_path(q, clearance=[0, 0, 0], tcp_xyz=np.zeros((3, 3)), valid=ok, within_bounds=ok[:2])
    with pytest.raises(HrievalError, match=r"expected a path of at least one waypoint"):
        evaluate_path(np.zeros((0, 6)), clearance=[], tcp_xyz=np.zeros((0, 3)), valid=ok[:0], within_bounds=ok[:0])
    with pytest.raises(HrievalError, match=r"q_b has shape \(2, 6\); expected the shape of q_a, \(3, 6\)"):
        pairwise_distance(q, np.zeros((2, 6)))


def test_choice_errors_list_the_valid_names():
    q = np.zeros((3, 2))
    with pytest.raises(HrievalError, match="unknown distance 'l3'; valid distances: l1, l2"):
        path_length(q, distance="l3")
    with pytest.raises(HrievalError, match="valid smoothness variants: moveit, ompl"):
        smoothness(q, variant="chomp")


@pytest.mark.parametrize("where", ["q", "tcp_xyz", "clearance"])
@pytest.mark.parametrize("n", [1, 4])
def test_non_finite_inputs_are_refused(where, n):
    arrays = {"q": np.zeros((n, 6)), "tcp_xyz": np.zeros((n, 3)), "clearance": np.ones(n)}
    target = arrays[where]
    target.flat[-1] = np.nan
    ok = np.ones(n, dtype=bool)
    with pytest.raises(HrievalError, match=rf"{where} of shape .* contains NaN"):
        evaluate_path(arrays["q"], clearance=arrays["clearance"], tcp_xyz=arrays["tcp_xyz"], valid=ok, within_bounds=ok)
    with pytest.raises(HrievalError, match="contains NaN or inf"):
        path_length(np.array([[0.0, np.inf], [1.0, 1.0]]))


def test_pairwise_distance_l1_and_l2():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]])
    b = np.array([[3.0, 4.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(pairwise_distance(a, b), [5.0, math.sqrt(8.0)], rtol=0, atol=1e-15)
    np.testing.assert_allclose(pairwise_distance(a, b, distance="l1"), [7.0, 4.0], rtol=0, atol=1e-15)


def test_tcp_length_in_metres():
    tcp = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.2, 0.0], [0.1, 0.2, -0.3]])
    assert tcp_length(tcp) == pytest.approx(0.6, abs=1e-15)
    assert tcp_length(tcp[:1]) == 0.0


# --- properties (docs/conventions.md, "Code conventions") ------------------------------------------------

coords = st.floats(min_value=-4.0, max_value=4.0, allow_nan=False, allow_infinity=False)


def paths(min_n: int = 2, max_n: int = 12):
    return st.integers(1, 6).flatmap(
        lambda dof: hnp.arrays(np.float64, st.tuples(st.integers(min_n, max_n), st.just(dof)), elements=coords)
    )


@settings(max_examples=150, deadline=None)
@given(q=paths(), distance=st.sampled_from(["l2", "l1"]))
def test_length_is_at_least_the_endpoint_distance(q, distance):
    straight = float(pairwise_distance(q[:1], q[-1:], distance=distance)[0])
    assert path_length(q, distance=distance) >= straight - 1e-12 * (1.0 + straight)


@settings(max_examples=150, deadline=None)
@given(q=paths(), distance=st.sampled_from(["l2", "l1"]), variant=st.sampled_from(["moveit", "ompl"]))
def test_reversing_keeps_length_and_smoothness(q, distance, variant):
    r = q[::-1]
    assert path_length(r, distance=distance) == pytest.approx(path_length(q, distance=distance), rel=1e-12, abs=1e-12)
    s = smoothness(q, variant=variant, distance=distance)
    assert smoothness(r, variant=variant, distance=distance) == pytest.approx(s, rel=1e-9, abs=1e-9)


def _insert_midpoints(q: np.ndarray, every: int) -> np.ndarray:
    """Insert the midpoint of every ``every``-th segment."""
    rows = [q[0]]
    for k in range(1, len(q)):
        if k % every == 0:
            rows.append(0.5 * (q[k - 1] + q[k]))
        rows.append(q[k])
    return np.array(rows)


def _no_reversal(q: np.ndarray) -> bool:
    """No zero segment and no triple turning back on itself (θ ≈ 0, cos θ ≈ 1). There the open interval
    −1 < cos θ < 1 makes the term jump between 0 and (2π)² on one ulp, in OMPL and MoveIt alike."""
    d = np.diff(q, axis=0)
    norm = np.sqrt((d * d).sum(axis=1))
    if not (norm > 0).all():
        return False
    cos_between = (d[:-1] * d[1:]).sum(axis=1) / (norm[:-1] * norm[1:])
    return bool((cos_between > -1.0 + 1e-6).all())


# small integer coordinates: segments well away from 0, so the check measures the formula, not rounding
well_separated = (
    st.integers(3, 8)
    .flatmap(lambda n: hnp.arrays(np.float64, (n, 3), elements=st.integers(-5, 5).map(float)))
    .filter(_no_reversal)
)


@settings(max_examples=150, deadline=None)
@given(q=paths(), every=st.integers(1, 3), distance=st.sampled_from(["l2", "l1"]))
def test_inserting_collinear_waypoints_keeps_length(q, every, distance):
    dense = _insert_midpoints(q, every)
    expected = path_length(q, distance=distance)
    assert path_length(dense, distance=distance) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(q=well_separated, every=st.integers(1, 3))
def test_inserting_collinear_waypoints_keeps_the_moveit_l2_sum_not_its_mean(q, every):
    """With L2 the turning angles are unchanged, so N · S_moveit is invariant; S_moveit itself is divided
    by the new N (the notes' formula) and drops by N_old / N_new when a turn exists."""
    dense = _insert_midpoints(q, every)
    s_old = smoothness(q, variant="moveit")
    s_new = smoothness(dense, variant="moveit")
    assert s_new * len(dense) == pytest.approx(s_old * len(q), rel=1e-9, abs=1e-9)
    assert s_new == pytest.approx(s_old * len(q) / len(dense), rel=1e-9, abs=1e-9)


def test_inserting_a_midpoint_changes_ompl_smoothness_and_l1_angles():
    """Counter-examples to the invariant one might expect, "inserting collinear waypoints changes no smoothness"."""
    corner = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    dense = _insert_midpoints(corner, 2)  # (0,0),(1,0),(1,0.5),(1,1)
    # OMPL: the turn (π/2) is divided by a + b = 2, then by a + b = 1.5
    assert smoothness(corner, variant="ompl") == pytest.approx((math.pi / 2) ** 2, abs=1e-12)
    assert smoothness(dense, variant="ompl") == pytest.approx((math.pi / 1.5) ** 2, abs=1e-12)
    # L1: A = (1, 0), B = (−1, 1) has cos θ = 1 (skipped); halving B gives cos θ = 0.5 (counted)
    q = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert smoothness(q, distance="l1") == 0.0
    q_half = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    expected = (2 * (math.pi - math.acos(0.5))) ** 2 / 4
    assert smoothness(q_half, distance="l1") == pytest.approx(expected, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    start=hnp.arrays(np.float64, 4, elements=coords),
    direction=hnp.arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(lambda d: float(np.abs(d).max()) > 0.5),
    steps=hnp.arrays(np.float64, st.integers(2, 15), elements=st.floats(0.1, 1.0)),
    distance=st.sampled_from(["l2", "l1"]),
)
def test_a_straight_line_has_zero_smoothness(start, direction, steps, distance):
    t = np.concatenate([[0.0], np.cumsum(steps)])
    q = start + t[:, None] * direction
    # rounding leaves cos θ up to ~eps·|q|/a ≈ 1e-13 above −1, so a term up to ~1e-12 / (a + b)² ≲ 1e-10
    assert smoothness(q, variant="moveit", distance=distance) == pytest.approx(0.0, abs=1e-9)
    assert smoothness(q, variant="ompl", distance=distance) == pytest.approx(0.0, abs=1e-9)
    assert path_length(q, distance=distance) == pytest.approx(
        float(pairwise_distance(q[:1], q[-1:], distance=distance)[0]), rel=1e-12
    )


@settings(max_examples=100, deadline=None)
@given(q=paths(min_n=0, max_n=2), variant=st.sampled_from(["moveit", "ompl"]))
def test_two_or_fewer_waypoints_have_zero_smoothness(q, variant):
    assert smoothness(q, variant=variant) == 0.0
    if len(q) <= 1:
        assert path_length(q) == 0.0


def test_straight_paths_have_smoothness_exactly_zero():
    """Rounding leaves 1e-16..1e-12 on a straight line; below SMOOTHNESS_TOLERANCE it is stored as 0."""
    from hrieval.metrics import SMOOTHNESS_TOLERANCE

    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b = rng.uniform(-3, 3, 6), rng.uniform(-3, 3, 6)
        q = a + np.linspace(0.0, 1.0, 37)[:, None] * (b - a)
        for variant in ("moveit", "ompl"):
            for distance in ("l2", "l1"):
                assert smoothness(q, variant=variant, distance=distance) == 0.0
        ok = np.ones(len(q), dtype=bool)
        m = evaluate_path(q, clearance=np.ones(len(q)), tcp_xyz=np.zeros((len(q), 3)), valid=ok, within_bounds=ok)
        assert m.smoothness == 0.0
    # a real turn above the tolerance is kept
    bent = np.array([[0.0] * 6, [1.0] + [0.0] * 5, [1.0, 1e-3] + [0.0] * 4])
    assert smoothness(bent) > SMOOTHNESS_TOLERANCE
