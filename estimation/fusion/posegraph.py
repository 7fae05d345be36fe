"""Pose graph of the registered views, its gauges and the acceptance guard of the corrections
(steps 2 to 4 of :mod:`estimation.fusion`)."""

from __future__ import annotations

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.se2 import compose, inverse, relative
from chainscout.estimation.fusion.homogeneous import matrix_to_se2, se2_to_matrix
from chainscout.estimation.fusion.types import FusionParams


def _planar_info(sigma_xy: float, sigma_theta: float, tz_info: float) -> np.ndarray:
    # Open3D orders the 6-vector (rx, ry, rz, tx, ty, tz); roll and pitch get a stiff weight so
    # the graph stays planar, the in-plane entries the stated uncertainty. Open3D reads the
    # (tz, tz) entry as the edge's correspondence count when it scales its line process, so it is
    # set to the registration edges' value rather than to a stiff one (z never moves anyway: every
    # edge is planar).
    stiff = 1e6
    return np.diag(
        [stiff, stiff, 1.0 / sigma_theta**2, 1.0 / sigma_xy**2, 1.0 / sigma_xy**2, tz_info]
    )


def _best_view_gauge(init, solved, covs, edges) -> np.ndarray:
    """Move each connected set of views (by registration edges) rigidly so that its view with
    the smallest prior covariance (trace) is back at its estimate."""
    n = len(init)
    parent = list(range(n))

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for e in edges:
        parent[root(e[0])] = root(e[1])
    out = solved.copy()
    comps: dict[int, list[int]] = {}
    for k in range(n):
        comps.setdefault(root(k), []).append(k)
    for members in comps.values():
        b = min(members, key=lambda k: float(np.trace(covs[k])))
        T = compose(init[b], inverse(solved[b]))
        for k in members:
            out[k] = compose(T, solved[k])
    return out


def _guard_corrections(init, poses, covs, idx, params: FusionParams) -> dict[int, str]:
    """Views whose correction ``poses - init`` has a squared Mahalanobis norm under their prior
    covariance above ``max_correction_chi2``: ``{view index: reason}``."""
    out: dict[int, str] = {}
    for k in idx:
        d = poses[k] - init[k]
        d[2] = wrap_angle(d[2])
        m2 = float(d @ np.linalg.solve(covs[k], d))
        if m2 > params.max_correction_chi2:
            out[int(k)] = (
                f"correction ({d[0]:.2f} m, {d[1]:.2f} m, {d[2]:.3f} rad) has Mahalanobis^2 "
                f"{m2:.1f} > {params.max_correction_chi2} under the pose's prior covariance"
            )
    return out


def _optimise_graph(poses: np.ndarray, edges, params: FusionParams, covs=None, rounds: int = 10):
    """Solve the pose graph; while the worst registration edge contradicts the solution (planar
    chi-square above ``max_edge_chi2``), drop it and solve again (one edge per round, so a wrong
    edge cannot take good ones down with it).

    Returns the optimised poses and the indices (into ``edges``) of the edges kept.
    """
    keep = list(range(len(edges)))
    out = _solve_graph(poses, edges, params, covs)
    # per edge once: its measured relative pose and the planar block of Open3D's
    # (rx, ry, rz, tx, ty, tz) information, (tx, ty, rz)
    src = np.array([e[0] for e in edges], dtype=int)
    tgt = np.array([e[1] for e in edges], dtype=int)
    meas = np.array([matrix_to_se2(e[2]) for e in edges]).reshape(-1, 3)
    sub = np.array([e[3][np.ix_([3, 4, 2], [3, 4, 2])] for e in edges]).reshape(-1, 3, 3)
    for _ in range(rounds):
        if not keep:
            break
        k = np.array(keep)
        r = relative(out[tgt[k]], out[src[k]]) - meas[k]
        r[:, 2] = wrap_angle(r[:, 2])
        chi2 = np.einsum("ei,eij,ej->e", r, sub[k], r)
        worst = int(np.argmax(chi2))  # the first of equal maxima, as the edges' order
        if not chi2[worst] > params.max_edge_chi2:
            break
        keep.remove(int(k[worst]))
        out = _solve_graph(poses, [edges[j] for j in keep], params, covs)
    return out, keep


def _solve_graph(poses: np.ndarray, edges, params: FusionParams, covs=None) -> np.ndarray:
    import open3d as o3d

    reg = o3d.pipelines.registration
    n = len(poses)
    graph = reg.PoseGraph()
    for p in poses:
        graph.nodes.append(reg.PoseGraphNode(se2_to_matrix(p)))
    anchor = n
    graph.nodes.append(reg.PoseGraphNode(np.eye(4)))
    tz = 1.0 / params.pair_sigma_xy**2
    prior = _planar_info(params.prior_sigma_xy, params.prior_sigma_theta, tz)
    for k, p in enumerate(poses):
        info = prior
        if covs is not None:
            # the prior's translation residual is not in the world frame for every solver
            # convention, so the position part is taken isotropic (mean of its two variances)
            c = covs[k]
            info = _planar_info(
                float(np.sqrt(0.5 * (c[0, 0] + c[1, 1]))), float(np.sqrt(c[2, 2])), tz
            )
        # edge convention: node_target^-1 * node_source == transformation
        graph.edges.append(reg.PoseGraphEdge(k, anchor, se2_to_matrix(p), info, uncertain=False))
    for s, t, T, info, _loop, _ in edges:
        # Open3D's line process judges "uncertain" edges against the initial estimate, whose
        # errors (the pose noise) exceed any good edge's scale, so it would switch off good
        # edges: all edges are certain and wrong ones are removed by _optimise_graph instead
        graph.edges.append(reg.PoseGraphEdge(s, t, T, info, uncertain=False))
    option = reg.GlobalOptimizationOption(
        max_correspondence_distance=params.icp_distances[-1],
        edge_prune_threshold=params.edge_prune_threshold,
        preference_loop_closure=1.0,
        reference_node=anchor,
    )
    reg.global_optimization(
        graph,
        reg.GlobalOptimizationLevenbergMarquardt(),
        reg.GlobalOptimizationConvergenceCriteria(),
        option,
    )
    ref = np.asarray(graph.nodes[anchor].pose)
    inv_ref = np.linalg.inv(ref)
    return np.array([matrix_to_se2(inv_ref @ np.asarray(graph.nodes[k].pose)) for k in range(n)])


def _chain(poses: np.ndarray, edges) -> np.ndarray:
    """Plain ICP chain: each view placed from its predecessor's registered pose (loop edges
    ignored); views after a failed link restart from their own estimate."""
    out = poses.copy()
    odo = {e[0]: e[2] for e in edges if not e[4] and e[0] == e[1] + 1}
    for k in range(1, len(poses)):
        if k in odo:
            out[k] = matrix_to_se2(se2_to_matrix(out[k - 1]) @ odo[k])
    return out
