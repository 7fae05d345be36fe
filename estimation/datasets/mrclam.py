"""Reader of the UTIAS MRCLAM multi-robot dataset (Leung, Barfoot, Liu, IJRR 2011).

A dataset folder holds ``Barcodes.dat`` (subject -> barcode), ``Landmark_Groundtruth.dat`` and, per
robot ``k`` in 1..5, ``Robotk_Odometry.dat`` (``t v omega``: commanded forward speed m/s and yaw
rate rad/s), ``Robotk_Measurement.dat`` (``t barcode range bearing``, m and rad, barcodes mapped to
subjects through ``Barcodes.dat``) and ``Robotk_Groundtruth.dat`` (Vicon ``t x y theta``). Times are
absolute Unix seconds. Subjects 1-5 are robots, 6-20 landmarks.

Policy on bad content: a line with the wrong number of columns or a token that is not a number
raises :class:`~core.errors.DatasetFormatError` naming the file and the 1-based line. Rows that
parse but cannot be used are skipped and counted in :attr:`MrclamDataset.skipped`: non-finite
values, negative or zero ranges, barcodes not in ``Barcodes.dat`` and rows whose time goes
backwards.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from chainscout.core.errors import DatasetFormatError, SolverFailed
from chainscout.estimation.relative_ekf import RelativeEKFParams

ROBOT_SUBJECTS = (1, 2, 3, 4, 5)


@dataclass(frozen=True, eq=False)
class RobotLog:
    """The three logs of one robot, time sorted.

    Attributes
    ----------
    robot : int
        Subject number 1..5.
    odometry : numpy.ndarray
        ``(N, 3)`` ``t`` s, ``v`` m/s, ``omega`` rad/s.
    measurements : numpy.ndarray
        ``(M, 4)`` ``t`` s, ``subject``, ``range`` m, ``bearing`` rad.
    groundtruth : numpy.ndarray
        ``(K, 4)`` ``t`` s, ``x`` m, ``y`` m, ``theta`` rad.
    """

    robot: int
    odometry: np.ndarray
    measurements: np.ndarray
    groundtruth: np.ndarray

    def detections_of(self, subject: int) -> np.ndarray:
        """``(L, 3)`` ``t, range, bearing`` of this robot's detections of ``subject``."""
        m = self.measurements
        return m[m[:, 1] == subject][:, [0, 2, 3]]


@dataclass(frozen=True, eq=False)
class MrclamDataset:
    """A loaded MRCLAM folder.

    Attributes
    ----------
    name : str
        Folder name, e.g. ``MRCLAM_Dataset6``.
    robots : dict[int, RobotLog]
    barcodes : dict[int, int]
        Barcode -> subject.
    landmarks : numpy.ndarray
        ``(L, 5)`` subject, x, y, std x, std y (m).
    skipped : dict[str, dict[str, int]]
        Per file name, rows skipped by reason.
    """

    name: str
    robots: dict
    barcodes: dict
    landmarks: np.ndarray
    skipped: dict = field(default_factory=dict)

    def total_skipped(self) -> int:
        """Rows skipped over all files."""
        return int(sum(sum(d.values()) for d in self.skipped.values()))


def read_table(path, ncols: int) -> np.ndarray:
    """Numeric rows of a whitespace-separated file with ``#`` comment lines.

    Parameters
    ----------
    path : str or Path
    ncols : int
        Required number of columns on every data line.

    Returns
    -------
    numpy.ndarray
        ``(rows, ncols)`` float array (``nan``/``inf`` tokens are kept for the caller to judge).

    Raises
    ------
    DatasetFormatError
        A data line with another column count or a non-numeric token (file and line named).
    """
    path = Path(path)
    try:  # fast path: numpy's C parser; any problem falls through to the line-by-line checks
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "empty input file" for comment-only files
            data = np.loadtxt(path, comments="#", ndmin=2, dtype=float)
        if data.shape[1] == ncols or data.size == 0:
            return data.reshape(-1, ncols)
    except ValueError:
        pass
    # split at "\n" only, so line numbers are an editor's (splitlines also breaks at \x0c etc.)
    lines = path.read_bytes().decode("utf-8", errors="replace").split("\n")
    tokens = []
    numbers = []
    for lineno, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) != ncols:
            raise DatasetFormatError(
                path, lineno, f"expected {ncols} columns, found {len(parts)}: {s[:60]!r}"
            )
        tokens.extend(parts)
        numbers.append(lineno)
    if not numbers:
        return np.zeros((0, ncols))
    try:
        data = np.array(tokens, dtype=float)
    except ValueError:
        # locate the offending token only on the slow path
        for k, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                raise DatasetFormatError(
                    path, numbers[k // ncols], f"not a number in column {k % ncols + 1}: {tok!r}"
                ) from None
        raise
    return data.reshape(-1, ncols)


def _clean_times(arr: np.ndarray, counts: dict) -> np.ndarray:
    """Drop non-finite rows and rows whose time goes backwards (counted)."""
    finite = np.all(np.isfinite(arr), axis=1)
    if (~finite).any():
        counts["non_finite"] = counts.get("non_finite", 0) + int((~finite).sum())
        arr = arr[finite]
    if len(arr) > 1:
        running = np.maximum.accumulate(arr[:, 0])
        back = arr[:, 0] < running
        if back.any():
            counts["time_backwards"] = counts.get("time_backwards", 0) + int(back.sum())
            arr = arr[~back]
    return arr


def load_mrclam(folder, robots=ROBOT_SUBJECTS) -> MrclamDataset:
    """Load an MRCLAM dataset folder.

    Parameters
    ----------
    folder : str or Path
        Folder with ``Barcodes.dat`` and the ``Robot*`` files.
    robots : sequence of int
        Robot subjects to load.

    Returns
    -------
    MrclamDataset

    Raises
    ------
    FileNotFoundError
        A required file is missing.
    DatasetFormatError
        A malformed line (file and line named) or an invalid barcode table.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a directory")
    bpath = folder / "Barcodes.dat"
    btab = read_table(bpath, 2)
    if not np.all(np.isfinite(btab)) or len(btab) == 0:
        raise DatasetFormatError(bpath, None, "barcode table is empty or holds non-finite values")
    barcodes = {int(b): int(s) for s, b in btab}
    if len(barcodes) != len(btab):
        raise DatasetFormatError(bpath, None, "a barcode is listed twice")
    lpath = folder / "Landmark_Groundtruth.dat"
    landmarks = read_table(lpath, 5) if lpath.exists() else np.zeros((0, 5))
    skipped: dict = {}
    logs = {}
    lut_keys = np.array(sorted(barcodes), dtype=float)
    lut_vals = np.array([barcodes[int(k)] for k in lut_keys], dtype=float)
    for r in robots:
        odo_name = f"Robot{r}_Odometry.dat"
        mea_name = f"Robot{r}_Measurement.dat"
        gt_name = f"Robot{r}_Groundtruth.dat"
        c_odo, c_mea, c_gt = {}, {}, {}
        odo = _clean_times(read_table(folder / odo_name, 3), c_odo)
        gt = _clean_times(read_table(folder / gt_name, 4), c_gt)
        mea = _clean_times(read_table(folder / mea_name, 4), c_mea)
        idx = np.searchsorted(lut_keys, mea[:, 1])
        idx_c = np.clip(idx, 0, len(lut_keys) - 1)
        known = lut_keys[idx_c] == mea[:, 1]
        if (~known).any():
            c_mea["unknown_barcode"] = int((~known).sum())
        bad_range = known & ~(mea[:, 2] > 0)
        if bad_range.any():
            c_mea["non_positive_range"] = int(bad_range.sum())
        keep = known & ~bad_range
        mea = mea[keep].copy()
        mea[:, 1] = lut_vals[idx_c[keep]]
        for name, c in ((odo_name, c_odo), (mea_name, c_mea), (gt_name, c_gt)):
            if c:
                skipped[name] = c
        logs[int(r)] = RobotLog(int(r), odo, mea, gt)
    return MrclamDataset(folder.name, logs, barcodes, landmarks, skipped)


# --- evaluation of the relative EKF on a robot pair ---------------------------------------------

#: Noise model used on MRCLAM for every pair, calibrated on Dataset6 only (all five robots) by
#: ``chainscout ekf --mrclam MRCLAM_Dataset6 --calibrate --out d6.json``
#: (:func:`chainscout.estimation.calibration.calibrate`; rounded to three figures here). Odometry:
#: the shape fitted on 1 s windows (4299), inflated for time-correlated errors to the 80 s
#: horizon (the 90th percentile over time of the time since the last detection of a pair) by
#: x10.2 (travel) and x3.0 (turn). Detections: range sd 4.3 % of the range, bearing sd 0.0107 rad
#: (90 % quantile-matched), errors correlated over 3.9 s. Heading drift: a turn-rate error of
#: variance 9.59e-6 (rad/s)^2 quantile-matched on the 159 s windows of the long horizon (the
#: 99th percentile of the time since a detection). Policies, not fits: the second-order
#: term of the range/bearing model added to the detection covariance, a hard gate at
#: the 0.999999 quantile with a robust band above the 0.95 quantile, and a track restarted
#: from the third gated detection of ``j`` in a row (heading from a two-way pair within 1 s,
#: else unknown) that keeps the old track as a second hypothesis (a gated burst is taken as
#: likely a misread as a lost track, 0.5), and the second-order motion term (the radial spread
#: a heading error gives the displacement since the heading was seen). ``lost_after`` stays off: holding back ``j``'s detections of ``i`` while lost
#: made pairs 2-3 and 4-2 worse (they carry the heading), NEES inside 0.92 -> 0.83 and
#: 0.93 -> 0.82.
MRCLAM_PARAMS = RelativeEKFParams(
    alpha1=0.00218,
    alpha2=0.0131,
    alpha3=0.000824,
    alpha4=0.0317,
    q_trans=1.64e-6,
    q_rot=1.23e-5,
    range_sigma=0.0001,
    range_sigma_per_m=0.0428,
    bearing_sigma=0.0107,
    detection_correlation_time=3.86,
    second_order=True,
    gate_probability=0.999999,
    inflate_probability=0.95,
    reinit_heading_sigma=math.pi,
    reinit_pair_window=1.0,
    heading_drift=9.59e-6,
    second_order_motion=True,
    restart_misassociation_probability=0.5,
)

#: MRCLAM odometry logs commanded velocities; the robots follow them about 0.2 s later (the
#: calibration's delay search: the median absolute turn error of 0.5 s windows against Vicon,
#: over all five robots of Dataset6, is smallest at this lag on a 0.01 s grid), s.
MRCLAM_ODOMETRY_DELAY = 0.2

#: Standard deviations of the given prior (position m, heading rad): Vicon ground truth at the start.
MRCLAM_PRIOR_SIGMA = (0.02, 0.02)


@dataclass(frozen=True)
class PairResult:
    """Relative EKF versus odometry-only dead reckoning for one ordered robot pair.

    Errors are taken at every filter step (``step`` s apart plus every detection time) against the
    Vicon relative pose interpolated to that time. All runs start from the ground-truth relative
    pose at the first time both robots have ground truth and odometry (a given prior).
    ``*_position_rmse_m`` is evo's APE translation RMSE and ``*_heading_rmse_rad`` its APE
    rotation-angle RMSE (see :mod:`estimation.trajectory_metrics`); ``batch_*`` score the batch
    MAP smoother (:mod:`estimation.smoother`) over the same data. ``evo`` holds, per estimator
    (``ekf``, ``batch``, ``odometry``), ``ape_trans_rmse_m``, ``ape_rot_rmse_rad``,
    ``rpe_trans_rmse_m`` and ``rpe_rot_rmse_rad``, with ``rpe_delta_s``.
    """

    observer: int
    target: int
    detections: int  # observer's detections of the target in the window
    reverse_detections: int  # target's detections of the observer in the window
    duration_s: float
    steps: int
    ekf_position_rmse_m: float
    ekf_heading_rmse_rad: float
    odometry_position_rmse_m: float
    odometry_heading_rmse_rad: float
    nees_mean: float
    nees_in_95_fraction: float  # steps whose 3-dof NEES is below the chi-square 95% quantile
    nis_mean: float
    gated_fraction: float  # gated / (accepted + gated) over both detection kinds
    accepted: int
    gated: int
    stale: int
    run_time_s: float
    inflated: int = 0  # updates applied in the robust band
    reinitialised: int = 0  # track restarts
    batch_position_rmse_m: float | None = None  # None when the batch smoother did not run
    batch_heading_rmse_rad: float | None = None
    batch_nees_mean: float | None = None
    batch_nees_in_95_fraction: float | None = None
    batch_downweighted: int | None = None  # detections the robust loss weighs below 0.5
    batch_time_s: float | None = None
    batch_error: str | None = None  # why the batch smoother gave no estimate, when it failed
    evo: dict = field(default_factory=dict)  # evo APE/RPE per estimator, see run_pair

    def as_dict(self) -> dict:
        """The fields as a JSON-ready dict."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def hold_mean(samples: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Mean of zero-order-held signals over the intervals of the grid ``t``.

    Parameters
    ----------
    samples : numpy.ndarray
        ``(N, 1 + C)`` rows ``t, value...``, sorted by time; each value holds until the next row
        (zero before the first one).
    t : numpy.ndarray
        ``(T,)`` increasing grid times.

    Returns
    -------
    numpy.ndarray
        ``(T - 1, C)`` mean of each signal over ``[t[k], t[k+1]]``.
    """
    ts, vals = samples[:, 0], samples[:, 1:]
    cum = np.zeros_like(vals)
    cum[1:] = np.cumsum(vals[:-1] * np.diff(ts)[:, None], axis=0)
    k = np.searchsorted(ts, t, side="right") - 1
    before = k < 0
    kc = np.clip(k, 0, None)
    integral = cum[kc] + vals[kc] * (t - ts[kc])[:, None]
    integral[before] = 0.0
    dt = np.diff(t)
    return np.diff(integral, axis=0) / dt[:, None]


def groundtruth_at(groundtruth: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Vicon pose ``(T, 3)`` linearly interpolated at ``t``; heading interpolated unwrapped."""
    from chainscout.core.angles import wrap_angle

    g = groundtruth
    th = np.interp(t, g[:, 0], np.unwrap(g[:, 3]))
    return np.column_stack(
        [np.interp(t, g[:, 0], g[:, 1]), np.interp(t, g[:, 0], g[:, 2]), wrap_angle(th)]
    )


def dead_reckon(start, v: np.ndarray, w: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """World poses ``(T, 3)`` from ``start`` integrating ``(T-1)`` steps (midpoint model)."""
    from chainscout.core.angles import wrap_angle

    phi = w * dt
    th = start[2] + np.concatenate([[0.0], np.cumsum(phi)])
    d = v * dt
    mid = th[:-1] + 0.5 * phi
    x = start[0] + np.concatenate([[0.0], np.cumsum(d * np.cos(mid))])
    y = start[1] + np.concatenate([[0.0], np.cumsum(d * np.sin(mid))])
    return np.column_stack([x, y, wrap_angle(th)])


def pair_window(ds: MrclamDataset, i: int, j: int, duration: float | None = None):
    """Start and end (s, absolute) where both robots have odometry and ground truth."""
    a, b = ds.robots[i], ds.robots[j]
    t0 = max(a.groundtruth[0, 0], b.groundtruth[0, 0], a.odometry[0, 0], b.odometry[0, 0])
    t1 = min(a.groundtruth[-1, 0], b.groundtruth[-1, 0], a.odometry[-1, 0], b.odometry[-1, 0])
    if duration is not None:
        t1 = min(t1, t0 + float(duration))
    if not t1 > t0:
        raise ValueError(
            f"robots {i} and {j}: no common time window with odometry and ground truth"
        )
    return float(t0), float(t1)


def run_pair(
    ds: MrclamDataset,
    i: int,
    j: int,
    params=None,
    step: float = 0.1,
    duration: float | None = None,
    lean: bool = False,
    start_offset: float = 0.0,
    return_traces: bool = False,
    odometry_delay: float | None = None,
    batch: bool = True,
    smoother_options=None,
    rpe_delta: float = 1.0,
):
    """Run the relative EKF of robot ``j`` in robot ``i``'s frame and score it.

    Parameters
    ----------
    ds : MrclamDataset
    i, j : int
        Observer and target robot subjects.
    params : RelativeEKFParams, optional
        Defaults to :data:`MRCLAM_PARAMS`.
    step : float
        Longest prediction step, s.
    duration : float, optional
        Limit of the run, s.
    lean : bool
        Use the lean filter instead of the filterpy one.
    start_offset : float
        Start this many seconds after the first common time, s.
    return_traces : bool
        Also return ``dict`` of arrays (times, estimates, covariances, truth, dead reckoning).
    odometry_delay : float, optional
        Time from a logged command to the motion it causes, s; defaults to
        :data:`MRCLAM_ODOMETRY_DELAY`. Dead reckoning uses the same shifted odometry.
    batch : bool
        Also run the batch MAP smoother over the same odometry, detections, noise and prior.
    smoother_options : SmootherParams, optional
        Options of the smoother (robust Huber loss on detections by default).
    rpe_delta : float
        Time between the poses of each evo RPE pair, s.

    Returns
    -------
    PairResult, or ``(PairResult, dict)`` with ``return_traces``.
    """
    import time as _time

    from scipy.stats import chi2

    from chainscout.core.se2 import relative
    from chainscout.estimation.relative_ekf import OBSERVER, TARGET, LeanRelativeEKF, RelativeEKF

    if i == j or i not in ds.robots or j not in ds.robots:
        raise ValueError(f"run_pair: need two different loaded robots, got {i} and {j}")
    p = params if params is not None else MRCLAM_PARAMS
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"run_pair: step must be > 0, got {step!r}")
    delay = MRCLAM_ODOMETRY_DELAY if odometry_delay is None else float(odometry_delay)
    if not np.isfinite(delay):
        raise ValueError(f"run_pair: odometry_delay must be finite, got {odometry_delay!r}")
    t0, t1 = pair_window(ds, i, j, None)
    t0 += max(delay, 0.0)
    t0 += float(start_offset)
    if duration is not None:
        t1 = min(t1, t0 + float(duration))
    if not t1 > t0:
        raise ValueError(f"robots {i} and {j}: empty time window")
    a, b = ds.robots[i], ds.robots[j]
    zij = a.detections_of(j)
    zji = b.detections_of(i)
    zij = zij[(zij[:, 0] > t0) & (zij[:, 0] <= t1)]
    zji = zji[(zji[:, 0] > t0) & (zji[:, 0] <= t1)]
    n_steps = int(np.ceil((t1 - t0) / step))
    grid = np.unique(np.concatenate([t0 + step * np.arange(n_steps), [t1], zij[:, 0], zji[:, 0]]))
    rel = grid - t0  # filter time, s since the start (keeps float resolution)
    dt = np.diff(rel)
    shift = np.array([delay, 0.0, 0.0])
    ui = hold_mean(a.odometry + shift, grid)
    uj = hold_mean(b.odometry + shift, grid)
    gi, gj = groundtruth_at(a.groundtruth, grid), groundtruth_at(b.groundtruth, grid)
    truth = relative(gi, gj)
    # events: (grid index, kind, z)
    ev_idx = np.concatenate([np.searchsorted(grid, zij[:, 0]), np.searchsorted(grid, zji[:, 0])])
    ev_kind = np.array([OBSERVER] * len(zij) + [TARGET] * len(zji), dtype=object)
    ev_z = np.concatenate([zij[:, 1:], zji[:, 1:]])
    order = np.argsort(ev_idx, kind="stable")
    ev_idx, ev_kind, ev_z = ev_idx[order], ev_kind[order], ev_z[order]

    prior_cov = np.diag(
        [MRCLAM_PRIOR_SIGMA[0] ** 2, MRCLAM_PRIOR_SIGMA[0] ** 2, MRCLAM_PRIOR_SIGMA[1] ** 2]
    )
    cls = LeanRelativeEKF if lean else RelativeEKF
    tic = _time.perf_counter()
    f = cls(p, truth[0], prior_cov, 0.0)
    T = len(grid)
    xs = np.empty((T, 3))
    Ps = np.empty((T, 3, 3))
    xs[0], Ps[0] = f.x, f.P
    e = 0
    n_ev = len(ev_idx)
    for k in range(1, T):
        f.predict_to(rel[k], ui[k - 1, 0], ui[k - 1, 1], uj[k - 1, 0], uj[k - 1, 1])
        while e < n_ev and ev_idx[e] == k:
            f.update_measurement(ev_kind[e], ev_z[e], rel[k], None)
            e += 1
        xs[k], Ps[k] = f.x, f.P
    run_time = _time.perf_counter() - tic

    dr = relative(
        dead_reckon(gi[0], ui[:, 0], ui[:, 1], dt), dead_reckon(gj[0], uj[:, 0], uj[:, 1], dt)
    )
    bx = None
    batch_error = None
    if batch:
        from chainscout.estimation.smoother import smooth

        odo = np.column_stack([ui, uj, dt])
        meas = zip(ev_idx, ev_kind, ev_z, strict=True)
        try:
            sm = smooth(odo, meas, truth[0], prior_cov, p, smoother_options, initial=xs)
            bx = sm.x
        except SolverFailed as e:  # reported on the pair, the EKF's figures stand
            batch, batch_error = False, str(e)
    evo = _evo_scores(grid, truth, {"ekf": xs, "batch": bx, "odometry": dr}, rpe_delta)
    nees = _nees(truth, xs, Ps)
    st = f.stats
    tried = st.accepted + st.gated
    bound = chi2.ppf(0.95, 3)
    batch_fields = {"batch_error": batch_error}
    if batch:
        bnees = _nees(truth, sm.x, sm.cov)
        batch_fields = {
            "batch_position_rmse_m": evo["batch"]["ape_trans_rmse_m"],
            "batch_heading_rmse_rad": evo["batch"]["ape_rot_rmse_rad"],
            "batch_nees_mean": float(np.mean(bnees)),
            "batch_nees_in_95_fraction": float(np.mean(bnees <= bound)),
            "batch_downweighted": sm.downweighted,
            "batch_time_s": float(sm.solve_time_s),
        }
    res = PairResult(
        observer=int(i),
        target=int(j),
        detections=len(zij),
        reverse_detections=len(zji),
        duration_s=float(t1 - t0),
        steps=int(T),
        ekf_position_rmse_m=evo["ekf"]["ape_trans_rmse_m"],
        ekf_heading_rmse_rad=evo["ekf"]["ape_rot_rmse_rad"],
        odometry_position_rmse_m=evo["odometry"]["ape_trans_rmse_m"],
        odometry_heading_rmse_rad=evo["odometry"]["ape_rot_rmse_rad"],
        nees_mean=float(np.mean(nees)),
        nees_in_95_fraction=float(np.mean(nees <= bound)),
        nis_mean=float(np.mean(st.nis)) if st.nis else float("nan"),
        gated_fraction=float(st.gated / tried) if tried else 0.0,
        accepted=st.accepted,
        gated=st.gated,
        stale=st.stale,
        run_time_s=float(run_time),
        inflated=st.inflated,
        reinitialised=st.reinitialised,
        evo=evo,
        **batch_fields,
    )
    if return_traces:
        return res, {
            "time": grid,
            "ekf": xs,
            "cov": Ps,
            "truth": truth,
            "odometry": dr,
            "nees": nees,
            "batch": bx,
            "batch_cov": sm.cov if batch else None,
        }
    return res


def _nees(truth, x, P) -> np.ndarray:
    """3-dof NEES per step with the heading error wrapped."""
    from chainscout.core.angles import wrap_angle

    err = np.column_stack([truth[:, :2] - x[:, :2], wrap_angle(truth[:, 2] - x[:, 2])])
    return np.einsum("ti,ti->t", err, np.linalg.solve(P, err[:, :, None])[:, :, 0])


def _evo_scores(t, truth, estimates: dict, rpe_delta: float) -> dict:
    """evo APE/RPE of each estimate (``None`` entries are left out) against the truth."""
    from chainscout.estimation.trajectory_metrics import pose_errors

    out = {"rpe_delta_s": float(rpe_delta)}
    for name, x in estimates.items():
        if x is not None:
            out[name] = pose_errors(t, truth, x, rpe_delta)
    return out


def robot_pairs(ds: MrclamDataset) -> list[tuple[int, int]]:
    """Ordered pairs ``(i, j)`` where ``i`` detects ``j`` at least once."""
    out = []
    for i, log in sorted(ds.robots.items()):
        for j in sorted(ds.robots):
            if j != i and np.any(log.measurements[:, 1] == j):
                out.append((i, j))
    return out
