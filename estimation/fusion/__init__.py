"""Multi-view LiDAR fusion: planar scans from several poses merged into one world-frame point cloud.

Each view is a 2-D scan (points in its sensor frame), the pose its robot believes it scanned from,
and the sensor height. The views are lifted to 3-D Open3D clouds, the poses are refined by
registration and the clouds are merged, voxel-downsampled and cleaned of outliers.

Registration
------------
1. Pairwise point-to-point ICP (Open3D) between overlapping views, initialised from the relative
   pose of the estimates and run coarse-to-fine over ``FusionParams.icp_distances``. Planar scans
   have no usable surface normals, hence point-to-point. Every ICP result is projected to SE(2).
   A pair is accepted when its fitness reaches ``min_fitness``, its inlier RMSE stays below
   ``max_inlier_rmse``, it has at least ``min_correspondences`` inlier matches (sparse planar
   views can "fit" on a handful of points), and its correction of the initial relative pose stays
   within ``max_correction_m`` / ``max_correction_rad``; a loop pair must also agree with the
   chain of odometry registrations between its views (``loop_gate_sigma``). Odometry pairs are
   registered first; a loop pair whose views that chain joins starts ICP from the relative pose
   the chain composes to and runs only its ``loop_icp_levels`` finest levels (the chain is
   millimetres off where the estimates are decimetres off, and coarse levels started from the
   estimates can lock onto an aliased optimum). Each view's points, KD-tree and wall normals are
   computed once and shared by all its pairs.
2. A pose graph over all views (Open3D ``PoseGraph`` + ``global_optimization``,
   Levenberg-Marquardt): consecutive views give odometry edges, other overlapping pairs give loop
   edges. Edge information matrices
   are Open3D's ``get_information_matrix_from_point_clouds``, computed from the matches already
   found for the pair's fitness (equal to Open3D's call), normalised per correspondence and
   scaled to the pair uncertainty ``pair_sigma_xy`` (SI units), with the translation block
   reweighted by the spread of the matched wall normals (point-to-point information alone is
   isotropic and would trust a corridor match along the corridor). While the edge the solution
   contradicts most has a planar chi-square above ``max_edge_chi2``, it is dropped and the graph
   is solved again. (Open3D's own line process is not used: it weighs edges against the initial
   estimate, whose errors are the pose noise itself, and would switch good edges off.)
3. The gauge: an extra anchor node fixed at the world origin is linked to every view by a prior
   edge carrying the view's estimated pose with the information of its covariance
   (``View.covariance``, else ``diag(prior_sigma**2)``). The scans fix the views' relative
   geometry; the priors fix where the whole set sits in the world (their weighted least-squares
   average) and hold views whose registrations all failed at their estimates.
4. The acceptance guard (pose graph only): a view whose correction has a squared Mahalanobis norm under its prior
   covariance above ``max_correction_chi2`` (99 % of chi-square with 3 degrees of freedom by
   default) is not moved: registration cannot justify a correction its own estimate rules out.
   Such views keep their estimated poses and are reported in ``FusionResult.rejected``.

All registration happens in the scan plane (z = 0); sensor heights only lift the output cloud.
Results are projected back to ``(x, y, yaw)``. Algorithms here do no I/O; :func:`write_cloud`,
:func:`write_top_down_png` and :func:`write_outputs` are the explicit writers.

Modules
-------
types
    :class:`FusionParams`, :class:`View`, :class:`PairResult`, :class:`FusionResult`.
homogeneous
    SE(2) poses as 4x4 matrices.
registration
    Pairwise ICP and the pair acceptance gates (step 1).
posegraph
    Pose-graph optimisation, gauges and the correction guard (steps 2 to 4).
pipeline
    :func:`fuse_views`, :func:`fuse_scans`.
metrics
    :func:`crispness`, :func:`pose_errors`.
outputs
    :func:`write_cloud`, :func:`write_top_down_png`, :func:`write_outputs`.
synthetic
    :func:`demo_room`, :func:`simulated_points`, :func:`perturb_poses`.
experiment
    :func:`registration_experiment`.
"""

from chainscout.estimation.fusion.experiment import registration_experiment
from chainscout.estimation.fusion.homogeneous import matrix_to_se2, se2_to_matrix
from chainscout.estimation.fusion.metrics import best_fit_se2, crispness, pose_errors
from chainscout.estimation.fusion.outputs import write_cloud, write_outputs, write_top_down_png
from chainscout.estimation.fusion.pipeline import fuse_scans, fuse_views
from chainscout.estimation.fusion.synthetic import demo_room, perturb_poses, simulated_points
from chainscout.estimation.fusion.types import (
    GAUGES,
    ICP_METHODS,
    OUTLIER_METHODS,
    FusionInputError,
    FusionParams,
    FusionResult,
    PairResult,
    View,
)

__all__ = [
    "GAUGES",
    "ICP_METHODS",
    "OUTLIER_METHODS",
    "FusionInputError",
    "FusionParams",
    "FusionResult",
    "PairResult",
    "View",
    "best_fit_se2",
    "crispness",
    "demo_room",
    "fuse_scans",
    "fuse_views",
    "matrix_to_se2",
    "perturb_poses",
    "pose_errors",
    "registration_experiment",
    "se2_to_matrix",
    "simulated_points",
    "write_cloud",
    "write_outputs",
    "write_top_down_png",
]
