"""The working mesh: edge split, edge collapse and flips keep the mesh valid.

Property tests: on jittered two-material meshes of the unit square and cube (the
interface the straight line or plane x = 1/2, carrying line or face elements), any
sequence of splits, collapses and flips leaves positive cells, a manifold, neighbours,
constraints and incidence equal to a rebuild from scratch (``WorkingMesh.check``), the
domain's and each material's area or volume unchanged, every cell on its material's side
of the interface, and the line/face elements exactly the interface's facets.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import signed_volumes

import odtmesh
from odtmesh.remesh import working
from odtmesh.remesh.working import WorkingMesh


def grid_mesh(dim: int, k: int, seed: int, jitter: float = 0.25) -> odtmesh.Mesh:
    """k^dim boxes split into simplices (2 triangles, 6 Kuhn tetrahedra), interior vertices
    jittered (those on x = 1/2 only along the plane), labels 1 (x < 1/2) and 2, the
    interface facets given as constrained elements (k even: the interface is a grid plane)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 1.0, k + 1)
    pts = np.array(np.meshgrid(*[g] * dim, indexing="ij")).reshape(dim, -1).T
    inner = ((pts > 0) & (pts < 1)).all(axis=1)
    jit = rng.uniform(-jitter, jitter, (int(inner.sum()), dim)) / k
    on_mid = np.isclose(pts[inner, 0], 0.5)
    jit[on_mid, 0] = 0.0
    pts[inner] += jit
    idx = np.arange((k + 1) ** dim).reshape([k + 1] * dim)
    cells = []
    for path in itertools.permutations(range(dim)):
        corner = np.zeros(dim, dtype=int)
        verts = [corner.copy()]
        for axis in path:
            corner[axis] = 1
            verts.append(corner.copy())
        sl = [tuple(slice(c, k + c) for c in v) for v in verts]
        cells.append(np.stack([idx[s].ravel() for s in sl], axis=1))
    cells = np.vstack(cells)
    centre = pts[cells].mean(axis=1)
    labels = np.where(centre[:, 0] < 0.5, 1, 2)
    mesh = odtmesh.Mesh(pts, cells, labels=labels)
    return odtmesh.Mesh(pts, cells, labels=labels, constrained=interface_facets(mesh.cells,
                        mesh.neighbours, labels))  # fmt: skip


def interface_facets(cells, nbr, labels) -> np.ndarray:
    c = cells.shape[1]
    out = []
    for k in range(c):
        u = nbr[:, k]
        hit = (u >= 0) & (labels[np.maximum(u, 0)] != labels)
        out.append(np.delete(cells[hit], k, axis=1))
    f = np.sort(np.vstack(out), axis=1)
    return np.unique(f, axis=0)


def measures(wm: WorkingMesh) -> dict[int, float]:
    vol = signed_volumes(wm.points, wm.cells)
    return {int(lab): float(vol[wm.labels == lab].sum()) for lab in (1, 2)}


def check_all(wm: WorkingMesh, before: dict[int, float]) -> None:
    wm.check()
    # the edges, as sorting the cells' vertex pairs gives them
    pairs = list(itertools.combinations(range(wm.dim + 1), 2))
    lo = np.array([[min(c[i], c[j]) for i, j in pairs] for c in wm.cells.tolist()])
    hi = np.array([[max(c[i], c[j]) for i, j in pairs] for c in wm.cells.tolist()])
    n = len(wm.points)
    keys, inv = np.unique(lo * n + hi, return_inverse=True)
    edges, ce = wm.edges()
    assert np.array_equal(edges, np.stack([keys // n, keys % n], axis=1))
    assert np.array_equal(ce, inv.reshape(lo.shape))
    # in any order: the same edges, each cell's pairs the same edges
    some, some_ce = wm.edges_any_order()
    assert len(some) == len(edges)
    assert np.array_equal(some[np.lexsort((some[:, 1], some[:, 0]))], edges)
    assert np.array_equal(some[some_ce], edges[ce])
    after = measures(wm)
    for lab in before:
        assert after[lab] == pytest.approx(before[lab], rel=1e-12, abs=1e-14)
    centre = wm.points[wm.cells].mean(axis=1)
    assert np.array_equal(wm.labels, np.where(centre[:, 0] < 0.5, 1, 2))
    got = np.unique(np.sort(wm.facets, axis=1), axis=0)
    want = interface_facets(wm.cells, wm.nbr, wm.labels)
    assert np.array_equal(got, want)
    assert ((wm.facet_origin >= 0) & (wm.facet_origin < wm.facets_in)).all()


def flip_pass(wm: WorkingMesh) -> int:
    d = wm.dim
    h = np.ascontiguousarray(2.0 * np.eye(d)[None])
    return wm.flip(h, np.zeros(0), np.zeros(0, dtype=bool), h, 1.0, 10 * wm.m)


ops = st.lists(
    st.tuples(
        st.sampled_from(
            [
                "split",
                "split-batch",
                "collapse",
                "collapse-batch",
                "flip",
                "flip-shapes",
                "reorder",
            ]  # fmt: skip
        ),  # fmt: skip
        st.integers(0, 10**6),
        st.integers(0, 10**6),
        st.floats(0.2, 0.8),
    ),  # fmt: skip
    min_size=1,
    max_size=25,
)

NO_METRIC = np.eye(3)[None]


def collapse(wm: WorkingMesh, cand) -> int:
    d = wm.dim
    return wm.collapse_edges(np.array(cand).reshape(-1, 2), NO_METRIC[:, :d, :d], np.inf)


def independent_edges(wm: WorkingMesh, rng) -> np.ndarray:
    """Edges no two of which share a cell: each cell votes for one of its edges at
    random, and an edge is taken when all its cells voted for it."""
    edges, ce = wm.edges()
    vote = ce[np.arange(wm.m), rng.integers(0, ce.shape[1], wm.m)]
    cells_of = np.bincount(ce.ravel(), minlength=len(edges))
    votes = np.bincount(vote, minlength=len(edges))
    return edges[np.flatnonzero(votes == cells_of)]


@pytest.mark.parametrize("dim,k", [(2, 6), (3, 4)])
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), steps=ops)
def test_any_sequence_of_operations_keeps_the_mesh_valid(dim, k, seed, steps):
    wm = WorkingMesh(grid_mesh(dim, k, seed))
    wm.facets_in = len(wm.facets)
    before = measures(wm)
    check_all(wm, before)
    rng = np.random.default_rng(seed)
    for op, i, j, s in steps:
        wm.star()  # kept: check() then finds an incidence an operation left stale
        t = i % wm.m
        a, b = (int(q) for q in wm.cells[t][[j % (dim + 1), (j + 1) % (dim + 1)]])
        if op == "split":
            n0, m0 = len(wm.points), wm.m
            ne = int(((wm.cells == a).any(axis=1) & (wm.cells == b).any(axis=1)).sum())
            (v,) = wm.split_edges(np.array([[a, b]]), s)
            assert v == n0 and wm.m == m0 + ne
            assert np.allclose(wm.points[v], wm.points[a] + s * (wm.points[b] - wm.points[a]))
        elif op == "split-batch":
            edges = independent_edges(wm, rng)
            n0, m0 = len(wm.points), wm.m
            new = wm.split_edges(edges, s)
            assert np.array_equal(new, n0 + np.arange(len(edges)))
            assert wm.m > m0 or not len(edges)
        elif op == "collapse":
            n_alive = int(wm.alive.sum())
            done = collapse(wm, [b, a])
            assert done in (0, 1) and int(wm.alive.sum()) == n_alive - done
        elif op == "collapse-batch":
            edges, _ = wm.edges()
            pick = edges[rng.permutation(len(edges))[: max(1, len(edges) // 3)]]
            flip = rng.random(len(pick)) < 0.5
            pick[flip] = pick[flip][:, ::-1]
            n_alive = int(wm.alive.sum())
            done = collapse(wm, pick)
            assert int(wm.alive.sum()) == n_alive - done
        elif op == "reorder":
            pts0, cells0, vo0 = wm.points.copy(), wm.cells.copy(), wm.vertex_origin.copy()
            shape0 = {tuple(sorted(map(tuple, pts0[c].tolist()))) for c in cells0}
            perm = wm.reorder()
            assert np.array_equal(wm.points, pts0[perm])
            assert np.array_equal(wm.vertex_origin, vo0[perm])
            assert {tuple(sorted(map(tuple, wm.points[c].tolist()))) for c in wm.cells} == shape0
            assert (np.diff(wm.cells.min(axis=1)) >= 0).all()
        elif op == "flip-shapes" and dim == 3:
            # flips that raise the worst dihedral angle (some passes make 3-2 flips alone)
            h = np.ascontiguousarray(2.0 * np.eye(3)[None])
            none = np.zeros(0), np.zeros(0, dtype=bool)
            wm.flip_shapes(h, *none, None, np.arange(wm.m), 1.0, 10 * wm.m)
        else:
            flip_pass(wm)
        check_all(wm, before)
        if rng.random() < 0.3:
            wm.drop_removed()
            check_all(wm, before)
    # back in the input's frame: the surviving input vertices first, then the new ones
    pts, cells, origin, vorigin, new_id = wm.compact()
    alive = np.flatnonzero(wm.alive)
    assert np.array_equal(pts[new_id[alive]], wm.points[alive])
    assert len(pts) == int(wm.alive.sum()) and cells.max() == len(pts) - 1
    old = vorigin >= 0
    assert (np.diff(vorigin[old]) > 0).all() and not np.any(np.diff(old.astype(int)) > 0)
    assert (signed_volumes(pts, cells) > 0).all() and len(origin) == len(cells)


def test_a_batch_split_refuses_two_edges_of_one_cell():
    wm = WorkingMesh(grid_mesh(2, 4, 0))
    c = wm.cells[0]
    cells0 = wm.cells.copy()
    with pytest.raises(ValueError, match="two of the edges"):
        wm.split_edges(np.array([[c[0], c[1]], [c[1], c[2]]]))
    with pytest.raises(ValueError, match="no edge"):
        far = np.argmax(np.linalg.norm(wm.points - wm.points[c[0]], axis=1))
        wm.split_edges(np.array([[c[0], far]]))
    for bad in ([c[0], len(wm.points)], [-1, c[0]]):  # a vertex the mesh does not have
        with pytest.raises(ValueError, match="no edge"):
            wm.split_edges(np.array([bad]))
    assert np.array_equal(cells0, wm.cells)


def test_collapses_keep_to_the_metric_length_limit():
    # a pass collapses many edges, and every edge it makes is at most lmax long
    mesh = grid_mesh(2, 8, 2)
    wm = WorkingMesh(mesh)
    edges, _ = wm.edges()
    old = {tuple(sorted(e)) for e in wm.vertex_origin[edges].tolist()}
    lmax = 2.2 / 8
    done = wm.collapse_edges(edges, np.eye(2)[None], lmax)
    assert done > 5
    wm.check()
    wm.drop_removed()
    edges, _ = wm.edges()
    made = [e for e in edges if tuple(sorted(wm.vertex_origin[e].tolist())) not in old]
    assert made
    lengths = np.linalg.norm(np.diff(wm.points[np.array(made)], axis=1)[:, 0], axis=1)
    assert lengths.max() <= lmax * (1 + 1e-12)


@pytest.mark.parametrize("dim,k", [(2, 4), (3, 4)])
def test_collapses_that_would_move_an_interface_or_a_pinned_vertex_are_refused(dim, k):
    mesh = grid_mesh(dim, k, 1)
    pinned = np.zeros(len(mesh.points), dtype=bool)
    wm = WorkingMesh(odtmesh.Mesh(mesh.points, mesh.cells, labels=mesh.labels, pinned=pinned,
                                  constrained=mesh.constrained))  # fmt: skip
    on_mid = np.flatnonzero(np.isclose(wm.points[:, 0], 0.5)
                            & ((wm.points > 0) & (wm.points < 1)).all(axis=1))  # fmt: skip
    refused = 0
    for b in on_mid:
        for t in wm.star_of(int(b)):
            for a in wm.cells[t]:
                if a != b and not np.isclose(wm.points[a, 0], 0.5):
                    snapshot = (wm.cells.copy(), wm.points.copy())
                    assert collapse(wm, [b, a]) == 0
                    assert np.array_equal(snapshot[0], wm.cells)
                    refused += 1
    assert refused > 0
    # a pinned interior vertex stays
    inner = np.flatnonzero(((wm.points > 0) & (wm.points < 1)).all(axis=1)
                           & ~np.isclose(wm.points[:, 0], 0.5))  # fmt: skip
    v = int(inner[0])
    wm.pinned[v] = True
    a = next(int(q) for q in wm.cells[wm.star_of(v)[0]] if q != v)
    assert collapse(wm, [v, a]) == 0


def test_collapses_that_would_invert_a_cell_are_refused():
    # strongly jittered interior: try every interior edge; where merging b into a would
    # leave a cell of b's star with non-positive area the collapse must be refused
    mesh = grid_mesh(2, 6, 7, jitter=0.45)
    wm0 = WorkingMesh(mesh)
    free = np.flatnonzero(wm0.free)
    inverting = 0
    for b in free:
        for a in np.unique(wm0.cells[wm0.star_of(int(b))]):
            if a == b:
                continue
            wm = WorkingMesh(mesh)
            keep = [t for t in wm.star_of(int(b)) if a not in wm.cells[t]]
            trial = wm.cells[keep].copy()
            trial[trial == b] = a
            star = wm.cells[wm.star_of(int(b))]
            floor = 0.01 * signed_volumes(wm.points, star).mean()
            worst = signed_volumes(wm.points, trial).min()
            if worst <= 0:
                inverting += 1
                assert collapse(wm, [b, a]) == 0
            elif worst > floor:  # no flattening either: the collapse is made
                assert collapse(wm, [b, a]) == 1
                wm.check()
    assert inverting > 0


def test_split_then_collapse_gives_back_the_mesh():
    mesh = grid_mesh(2, 4, 3)
    wm = WorkingMesh(mesh)
    wm.facets_in = len(wm.facets)
    before = measures(wm)
    cells0 = {tuple(sorted(c)) for c in wm.cells.tolist()}
    a, b = (int(q) for q in wm.cells[5][:2])
    (v,) = wm.split_edges(np.array([[a, b]]))
    assert collapse(wm, [v, a]) == 1
    check_all(wm, before)
    assert {tuple(sorted(c)) for c in wm.cells.tolist()} == cells0


def test_tetrahedral_collapses_keep_the_worst_mean_ratio():
    # with a shape floor q, a collapse never makes a cell's mean ratio (in the metric)
    # lower than min(q, the worst of the star before)
    from odtmesh.kernels.shape import mean_ratios

    mesh = grid_mesh(3, 4, 1)
    rng = np.random.default_rng(0)
    pts = np.array(mesh.points)
    inner = ((pts > 1e-9) & (pts < 1 - 1e-9)).all(axis=1)
    pts[inner] += rng.uniform(-0.03, 0.03, (int(inner.sum()), 3))
    m = np.diag([4.0, 1.0, 1.0])[None]
    for floor in (0.0, 0.4):
        wm = WorkingMesh(odtmesh.Mesh(pts, mesh.cells))
        before = mean_ratios(wm.points, m, wm.cells).min()
        edges, _ = wm.edges()
        cand = np.stack([edges, edges[:, ::-1]], axis=1).reshape(-1, 2)
        done = wm.collapse_edges(cand, m, np.inf, floor)
        wm.check()
        after = mean_ratios(wm.points, m, wm.cells).min()
        if floor:
            assert done > 0 and after >= min(floor, before) - 1e-12
        else:
            unguarded = after
    assert unguarded < min(0.4, before)  # the guard is what keeps it


def test_flips_patch_the_incidence_when_they_change_few_cells():
    """A flip pass that changes few cells patches the incidence in place (kept, equal to
    a rebuild); one that changes many lets it go, to be rebuilt when next asked for."""
    wm = WorkingMesh(grid_mesh(2, 40, 3))
    wm.star()
    many = flip_pass(wm)
    assert 2 * many * working.PATCH_AT_MOST > wm.m and wm._star is None
    wm.check()
    rng = np.random.default_rng(4)
    inner = np.flatnonzero(~wm.fixed())
    for v in rng.choice(inner, 3, replace=False):  # nudge three vertices: a few flips
        nearest = np.sort(np.linalg.norm(wm.points - wm.points[v], axis=1))[1]
        for _ in range(50):
            trial = wm.points[v] + rng.normal(0, 0.4 * nearest, 2)
            old = wm.points[v].copy()
            wm.points[v] = trial
            if signed_volumes(wm.points, wm.cells).min() > 0:
                break
            wm.points[v] = old
    wm.star()
    few = flip_pass(wm)
    assert 0 < few and 2 * few * working.PATCH_AT_MOST <= wm.m
    assert wm._star is not None
    wm.check()  # the patched incidence is the rebuilt one
