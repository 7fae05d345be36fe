"""Closed-loop evaluation of one follower behind one leader: leader profiles, noise, settling time.

Used by the convergence tests, the notebook and the benchmark, so that all three measure the same
thing. Pure computation: no plotting or I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chainscout.core.kinematics import step
from chainscout.core.se2 import compose, relative
from chainscout.core.types import Command, Pose2D, State
from chainscout.formation.control.base import positive
from chainscout.formation.virtual import FormationOffset, follower_errors, virtual_pose_of

PROFILES = ("straight", "circle", "s_curve", "reverse")


@dataclass(frozen=True)
class LeaderProfile:
    """A leader velocity profile ``t -> (v_L, omega_L)``.

    Attributes
    ----------
    kind : str
        ``"straight"``, ``"circle"``, ``"s_curve"`` (yaw rate ``omega sin(2 pi t / period)``) or
        ``"reverse"`` (forward, then backwards from ``t = period / 2``).
    v : float
        Leader speed, m/s.
    omega : float
        Yaw rate (circle) or its amplitude (S-curve), rad/s.
    period : float
        S-curve period / reverse switch time x 2, s.
    """

    kind: str = "straight"
    v: float = 0.5
    omega: float = 0.1
    period: float = 20.0

    def __post_init__(self):
        if self.kind not in PROFILES:
            raise ValueError(f"LeaderProfile.kind must be one of {PROFILES}, got {self.kind!r}")
        positive(self, "period")
        if not np.isfinite(self.v) or not np.isfinite(self.omega):
            raise ValueError("LeaderProfile.v and .omega must be finite")

    def command(self, t: float) -> Command:
        if self.kind == "straight":
            return Command(self.v, 0.0)
        if self.kind == "circle":
            return Command(self.v, self.omega)
        if self.kind == "s_curve":
            return Command(self.v, self.omega * np.sin(2.0 * np.pi * t / self.period))
        return Command(self.v if t < 0.5 * self.period else -self.v, 0.0)


@dataclass(frozen=True)
class NoiseModel:
    """Gaussian noise on what the follower knows of its leader.

    Attributes
    ----------
    sigma_v : float
        Std of the leader speed the follower receives, m/s.
    sigma_omega : float
        Std of the leader yaw rate it receives, rad/s.
    sigma_xy : float
        Std of each coordinate of the measured leader position in the follower frame, m.
    sigma_theta : float
        Std of the measured relative heading, rad.
    """

    sigma_v: float = 0.0
    sigma_omega: float = 0.0
    sigma_xy: float = 0.0
    sigma_theta: float = 0.0

    def __post_init__(self):
        for n in ("sigma_v", "sigma_omega", "sigma_xy", "sigma_theta"):
            v = getattr(self, n)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"NoiseModel.{n} must be >= 0, got {v!r}")

    def perturb(self, follower_pose, leader: State, cmd: Command, rng: np.random.Generator):
        """Noisy ``(leader State, leader Command)`` as the follower perceives them."""
        rel = relative(follower_pose, leader.pose.as_array())
        n = rng.standard_normal(5)
        rel = rel + np.array([self.sigma_xy * n[0], self.sigma_xy * n[1], self.sigma_theta * n[2]])
        pose = Pose2D.from_array(compose(follower_pose, rel))
        ncmd = Command(cmd.v + self.sigma_v * n[3], cmd.omega + self.sigma_omega * n[4], cmd.vy)
        return State(pose, ncmd.v, ncmd.omega, ncmd.vy), ncmd


def initial_follower_pose(leader_pose, offset: FormationOffset, errors) -> np.ndarray:
    """Follower pose whose follower-frame errors to the virtual robot are ``errors``."""
    vp = virtual_pose_of(leader_pose, offset)
    ex, ey, eth = (float(x) for x in errors)
    th = vp[2] - eth
    c, s = np.cos(th), np.sin(th)
    return np.array([vp[0] - (c * ex - s * ey), vp[1] - (s * ex + c * ey), th])


def run_closed_loop(
    controller,
    profile: LeaderProfile,
    offset: FormationOffset,
    initial_errors,
    duration: float,
    dt: float = 0.1,
    noise: NoiseModel | None = None,
    rng: np.random.Generator | None = None,
    substeps: int = 1,
    obstacles=None,
) -> dict:
    """Simulate a leader on ``profile`` and one follower driven by ``controller``.

    Both robots move with :func:`core.kinematics.step` (the follower with its own model), the
    follower's command held for ``dt`` and integrated in ``substeps`` Euler steps. ``obstacles``
    (static :class:`planning.local.Obstacles` or ``(M, 2)`` points) is passed to the controller.

    Returns
    -------
    dict
        ``t (K,)``, ``errors (K, 3)`` (true errors to the tracked reference), ``errors_virtual
        (K, 3)`` (paper errors), ``V (K,)``, ``commands (K, 3)`` ``[v, vy, omega]``, ``status``
        (list of str), ``leader (K, 3)``, ``follower (K, 3)`` poses, ``solve_time_s (K,)``.
    """
    for name, value in (("duration", duration), ("dt", dt)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"run_closed_loop: {name} must be > 0, got {value!r}")
    if noise is not None and rng is None:
        raise ValueError("rng is required with a noise model")
    controller.reset()
    n = int(round(duration / dt))
    lp = np.zeros(3)
    fp = initial_follower_pose(lp, offset, initial_errors)
    fv = np.zeros(3)
    model = controller.limits.model
    out = {k: [] for k in ("t", "errors", "errors_virtual", "V", "commands", "status")}
    out.update(leader=[], follower=[], solve_time_s=[])
    clean = None
    for k in range(n):
        t = k * dt
        lcmd = profile.command(t)
        leader = State(Pose2D.from_array(lp), lcmd.v, lcmd.omega)
        follower = State(Pose2D.from_array(fp), fv[0], fv[2], fv[1])
        if noise is not None:
            seen, seen_cmd = noise.perturb(fp, leader, lcmd, rng)
            if clean is None:
                clean = type(controller)(controller.limits, controller.params)
            truth = clean.command(follower, leader, lcmd, offset, dt)
        else:
            seen, seen_cmd = leader, lcmd
        res = controller.command(follower, seen, seen_cmd, offset, dt, obstacles)
        if noise is not None:
            e_true = truth.errors
            v_true = truth.info["V"]
        else:
            e_true, v_true = res.errors, res.info["V"]
        out["t"].append(t)
        out["errors"].append(e_true)
        out["errors_virtual"].append(follower_errors(virtual_pose_of(lp, offset), fp))
        out["V"].append(v_true)
        out["commands"].append(res.command.as_array())
        out["status"].append(res.status)
        out["leader"].append(lp.copy())
        out["follower"].append(fp.copy())
        out["solve_time_s"].append(res.info.get("solve_time_s", 0.0))
        u = res.command.as_array()
        h = dt / substeps
        for _ in range(substeps):
            fp = step(fp, u, h, model)
            lp = step(lp, lcmd.as_array(), h, "unicycle")
        fv = u
    return {k: (v if k == "status" else np.asarray(v)) for k, v in out.items()}


def settling_time(t, errors, tol_xy: float = 0.05, tol_theta: float = 0.05) -> float:
    """First time after which ``|e_x|, |e_y| < tol_xy`` and ``|e_theta| < tol_theta`` hold for the
    rest of the run, s; ``inf`` if they do not hold at the end."""
    e = np.abs(np.asarray(errors))
    inside = (e[:, 0] < tol_xy) & (e[:, 1] < tol_xy) & (e[:, 2] < tol_theta)
    if not inside[-1]:
        return float("inf")
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[min(outside[-1] + 1, len(t) - 1)])


def control_effort(commands, dt: float) -> float:
    """Integral of the squared command, ``sum(|u|^2) dt`` (m^2/s and rad^2/s mixed), per run."""
    u = np.asarray(commands)
    return float(np.sum(u * u) * dt)


def run_formation(
    controllers,
    topology,
    profile: LeaderProfile,
    duration: float,
    dt: float = 0.1,
    initial_errors=None,
) -> dict:
    """Simulate a leader and ``len(topology)`` followers, each tracking its reference robot's
    virtual robot (:mod:`formation.topology`), the reference robot's executed command as its
    leader command.

    Followers are placed on their virtual robots plus ``initial_errors`` (``(n_f, 3)``, default 0),
    in topology order (a convoy is built front to back). Returns ``t (K,)``, ``poses (K, n, 3)``,
    ``errors (K, n_f, 3)``, ``step_s (K, n_f)`` (wall time of each ``command`` call, s) and
    ``solve_s (K, n_f)`` (the solver's share where the controller reports one, else 0) and
    ``cpu_s (K, n_f)`` (process CPU time of each call, s: unaffected by other processes).
    """
    import time

    n_f = len(topology)
    if len(controllers) != n_f:
        raise ValueError(f"need {n_f} controllers, got {len(controllers)}")
    e0 = np.zeros((n_f, 3)) if initial_errors is None else np.asarray(initial_errors, float)
    poses = np.zeros((n_f + 1, 3))
    for i, (ref, off) in enumerate(topology):
        poses[i + 1] = initial_follower_pose(poses[ref], off, e0[i])
    vel = np.zeros((n_f + 1, 3))  # [v, vy, omega] executed in the last step
    for c in controllers:
        c.reset()
    n = int(round(duration / dt))
    out_t, out_p, out_e, out_s, out_solve, out_cpu = [], [], [], [], [], []
    for k in range(n):
        lcmd = profile.command(k * dt)
        cmds = [lcmd.as_array()]
        errs, times, solves, cpus = [], [], [], []
        for i, ((ref, off), ctrl) in enumerate(zip(topology, controllers, strict=True)):
            rv = vel[ref] if ref > 0 else lcmd.as_array()
            leader = State(Pose2D.from_array(poses[ref]), rv[0], rv[2], rv[1])
            me = State(Pose2D.from_array(poses[i + 1]), vel[i + 1, 0], vel[i + 1, 2], vel[i + 1, 1])
            t0, c0 = time.perf_counter(), time.process_time()
            res = ctrl.command(me, leader, Command(rv[0], rv[2], rv[1]), off, dt)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            errs.append(res.errors)
            solves.append(res.info.get("solve_time_s", 0.0))
            cmds.append(res.command.as_array())
        out_t.append(k * dt)
        out_p.append(poses.copy())
        out_e.append(errs)
        out_s.append(times)
        out_solve.append(solves)
        out_cpu.append(cpus)
        for i, u in enumerate(cmds):
            model = "unicycle" if i == 0 else controllers[i - 1].limits.model
            poses[i] = step(poses[i], u, dt, model)
        vel = np.asarray(cmds)
    return {
        "t": np.asarray(out_t),
        "poses": np.asarray(out_p),
        "errors": np.asarray(out_e),
        "step_s": np.asarray(out_s),
        "solve_s": np.asarray(out_solve),
        "cpu_s": np.asarray(out_cpu),
    }
