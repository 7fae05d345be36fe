"""The team's own policy, one control tick: the leader's planner decision, who waits, each
robot's command (leader: local controller on the planned path; follower: follower law or local
controller towards its virtual robot, in the rigid formation of Eq. 2 or on the predecessor's
trail, per ``control.formation``; monitor: face the successor) and the last one-step braking
check.

Functions over a :class:`~chainscout.simulation.mission.Mission` ``m``; the state they keep on it
is set by :func:`reset`.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from chainscout.core.angles import wrap_angle
from chainscout.core.kinematics import rollout
from chainscout.core.kinematics import step as kin_step
from chainscout.core.se2 import compose
from chainscout.core.types import Command, Pose2D, State
from chainscout.formation.switching import (
    RIGID,
    TRAIL,
    SwitchParams,
    SwitchState,
    blended_virtual,
    has_room,
    next_state,
)
from chainscout.formation.virtual import staggered_offsets, virtual_pose_of
from chainscout.simulation.mission import detour, estimate, evade, faults, sensing
from chainscout.simulation.mission.constants import (
    STATUS_EXPLORED,
    STATUS_EXPLORED_IN_REACH,
    STATUS_REACHED,
    STATUS_TIMEOUT,
    STATUS_UNREACHABLE,
)
from chainscout.simulation.mission.controllers import (
    crop_points,
    path_window,
    pursue,
    trail_virtual,
)


def reset(m) -> None:
    """The policy's state at the start: every robot standing, no plan, the trails seeded."""
    sc = m.scenario
    poses = m.true_poses()
    m.cmds = [Command.stop() for _ in range(m.n)]
    # what each follower has recorded of its predecessor's (estimated) positions; at the start
    # the team lines up, so the straight segment between the two seeds it
    m.est_trails = [
        [poses[i, :2].copy(), poses[i + 1, :2].copy()] if i + 1 < m.n else [] for i in range(m.n)
    ]
    m.leader_done_status = None
    m.leader_done_time = None
    m.decision = None
    m.leader_path = None
    m.replans = 0
    m.planner_errors = []
    m.planner_recoveries = []
    m._recover_at = None
    m._replan_check = True
    m.local_status = {}
    m.follower_status = {}
    m.mode_counts = {"follower-law": 0, "local": 0, "trail": 0, "brake": 0, "wait": 0}
    m._waiting = [False] * m.n
    m._crop_cache = {}
    m._point_memory = [np.empty((0, 2)) for _ in range(m.n)]
    m.solve_times = []
    init_formation(m)
    # farthest an obstacle can matter to a controller: its horizon at full speed plus margins
    c = sc.control
    m._reach_radius = sc.team.v_max * c.reach_time + sc.team.radius + c.reach_margin


def init_formation(m) -> None:
    """Each follower's rigid offset (a staggered column, ``d_LV = team.spacing``, see
    :func:`~chainscout.formation.virtual.staggered_offsets`; robot ``n - 2``, right behind the
    leader, is its first follower) and its formation mode: ``auto`` starts in the column the
    team lines up in."""
    sc = m.scenario
    c = sc.control
    offs = staggered_offsets(max(m.n - 1, 0), sc.team.spacing, c.formation_angle)
    m.rigid_offsets = [offs[m.n - 2 - i] for i in range(m.n - 1)]
    m.switch_params = SwitchParams(
        clearance=sc.team.radius + c.formation_margin,
        corridor=sc.team.radius,
        hold_time=c.formation_hold,
        blend_time=c.formation_blend,
    )
    rigid = c.formation == RIGID
    m.formation_state = [SwitchState(RIGID if rigid else TRAIL, 0.0, float(rigid))] * (m.n - 1)


def formation_weight(m, i: int, pred, speed: float, me) -> float:
    """Follower ``i``'s rigid share this tick (see :mod:`chainscout.formation.switching`):
    ``control.formation`` rigid 1, trail 0, ``auto`` by the switching rule on the known map for
    the rigid virtual robot of its predecessor's estimated pose ``pred``, now and where the
    predecessor will be ``control.formation_blend`` s ahead at ``speed`` (m/s); the straight way
    from the follower (at ``me``) to its rigid place must be free too."""
    c = m.scenario.control
    if c.formation != "auto":
        return m.formation_state[i].weight
    ahead = speed * c.formation_blend
    virt = virtual_pose_of(pred, m.rigid_offsets[i])
    room = has_room(m.known, me, virt[:2], m.switch_params)
    for p in (pred, pred + ahead * np.array([math.cos(pred[2]), math.sin(pred[2]), 0.0])):
        virt = virtual_pose_of(p, m.rigid_offsets[i])
        room = room and has_room(m.known, p[:2], virt[:2], m.switch_params)
    m.formation_state[i] = next_state(m.formation_state[i], room, m.dt_control, m.switch_params)
    return m.formation_state[i].weight


def decide_leader(m) -> None:
    """Step the leader's planner after each map update (it re-plans only when needed)."""
    from chainscout.core.errors import PlanningError

    lead = m.n - 1
    if m.chain.is_monitor(lead) or m.leader_done_status is not None:
        return
    sc = m.scenario
    if m._recover_at is not None:
        if m.t < m._recover_at:
            return  # holding before the map is cleared
        recover(m)
    detour.update(m)
    if not (m._replan_check or m.decision is None):
        return
    m._replan_check = False
    # exploring within the chain's reach, the leader no longer heads for the goal (only, at the
    # end, for the best place it found)
    goal = m.goal_xy if sc.exploration.mode == "goal-known" and not m._in_reach else m._reach_goal
    t0 = _time.perf_counter()
    try:
        dec = m.planner.step(m.known, m.world.pose(lead), goal)
    except PlanningError as e:  # e.g. noise marked the leader's own cell occupied
        m.planner_errors.append(f"t={m.t:.1f}s: {e}")
        dec = None
    m.planning_time += _time.perf_counter() - t0
    if dec is None:
        return
    m.decision = dec
    m.replans += int(dec.replanned)
    if dec.path is not None:
        m.leader_path = dec.path.points[dec.index :]
    status = dec.status
    if goal is None and m.goal_xy is not None and status == "moving" and not m._in_reach:
        # mode (b): the target is found once the LiDAR has seen its cell
        gc = m.known.world_to_cell(m.goal_xy)
        if m.known.is_free(gc):
            status = STATUS_REACHED
    gave_up = status == STATUS_UNREACHABLE or (status == STATUS_EXPLORED and goal is not None)
    if gave_up and detour.active(m):
        # the zone around a blocking disc closed the last way: wait behind the disc instead
        detour.lift(m, "no way around", gave_up=True)
        return
    if gave_up and m.world.discs and len(m.planner_recoveries) < sc.exploration.recoveries:
        # among moving obstacles the known map can hold one that stood still: hold, then forget
        # the occupied cells around the leader and plan afresh (Nav2's clear-costmap recovery)
        m._recover_at = m.t + sc.exploration.recovery_wait
        m.leader_path = None
        m.planner_recoveries.append({"time_s": round(m.t, 3), "status": status})
        return
    if m._in_reach and status in (STATUS_EXPLORED, STATUS_REACHED, STATUS_UNREACHABLE):
        from chainscout.simulation.mission.supervise import reach_ended

        status = reach_ended(m, status)
        if status is None:
            return  # on its way to the best place it found
    if status in (STATUS_REACHED, STATUS_EXPLORED, STATUS_EXPLORED_IN_REACH, STATUS_UNREACHABLE):
        m.leader_done_status = status
        m.leader_done_time = m.t
    elif status == STATUS_TIMEOUT:
        m.leader_done_status = STATUS_TIMEOUT
        m.leader_done_time = m.t


def recover(m) -> None:
    """End a recovery hold: forget the occupied cells around the leader, plan afresh."""
    sc = m.scenario
    lead = m.n - 1
    forgotten = m.mapper.forget_occupied(m.world.pose(lead).xy, sc.exploration.recovery_radius)
    m.planner_recoveries[-1]["cells_forgotten"] = forgotten
    sensing.refresh_known(m)
    m.planner.reset()
    m.decision = None
    m._recover_at = None


def obstacles(m, i: int):
    """What robot ``i``'s controllers are told: the static returns around it (its latest scan,
    or the local point map with ``control.point_memory``), teammates as discs with their
    (communicated) velocities, and the moving discs: with ``control.obstacles: truth`` their
    true centres and velocities, with ``tracked`` the robot's own confirmed tracks
    (:func:`~chainscout.simulation.mission.sensing.own_track_discs`), with ``scan`` nothing
    beyond their returns among the static points."""
    from chainscout.planning.local import Obstacles

    sc = m.scenario
    P = m.true_states()
    others = [j for j in range(m.n) if j != i]
    centres = P[others, :2]
    th, v, vy = P[others, 2], P[others, 3], P[others, 4]
    # body velocities into the world (vy is 0 for a unicycle)
    vel = np.column_stack([v * np.cos(th) - vy * np.sin(th), v * np.sin(th) + vy * np.cos(th)])
    radii = np.full(len(others), sc.team.radius)
    growth = None  # teammates and true discs: no uncertainty of their own
    if sc.control.obstacles == "truth" and m.world.disc_states:
        centres = np.vstack([centres, [st.xy for st in m.world.disc_states]])
        vel = np.vstack([vel, [st.velocity for st in m.world.disc_states]])
        radii = np.concatenate([radii, [d.radius for d in m.world.discs]])
    elif sc.control.obstacles == "tracked":
        from chainscout.simulation.mission.sensing import own_track_discs

        c, u, r, g = own_track_discs(m, i)
        centres, vel = np.vstack([centres, c]), np.vstack([vel, u])
        radii = np.concatenate([radii, r])
        growth = np.concatenate([np.zeros(len(others)), g])
    return Obstacles(
        points=obstacle_points(m, i), centers=centres, velocities=vel, radii=radii, growth=growth
    )


def obstacle_points(m, i: int) -> np.ndarray:
    """Static obstacle points around robot ``i`` (cropped to the controllers' reach, one per
    ``control.obstacle_voxel`` square), recomputed once per scan."""
    st = m.scans_static[i]
    if st is None:
        return np.empty((0, 2))
    key = (i, m.scan_seq[i])
    if m._crop_cache.get(i, (None,))[0] != key:
        c = m.scenario.control
        xy = m.world.pose(i).xy
        pts = st.points_world()
        radius = m._reach_radius + c.crop_margin
        if c.point_memory and c.obstacles == "tracked":
            # only what the known map explains is remembered: a return that may be a disc not
            # yet confirmed as a track counts now but is not kept as a wall. What the map
            # explained once but no longer does (a disc mapped while it stood, since cleared
            # by the beams through it) is forgotten.
            from chainscout.simulation.mission.sensing import map_explained

            old = m._point_memory[i]
            if len(old):
                old = old[map_explained(m, i, old)]
            mem = np.vstack([old, pts[map_explained(m, i, pts)]])
            m._point_memory[i] = crop_points(mem, xy, radius, c.obstacle_voxel)
            pts = np.vstack([m._point_memory[i], pts])
        elif c.point_memory:
            # the walls do not move: what was seen around the robot stays valid, so a disc
            # right at the robot cannot shadow the walls behind it
            pts = np.vstack([m._point_memory[i], pts])
        # a margin wider than the reach covers the motion until the next scan
        full = crop_points(pts, xy, radius, c.obstacle_voxel)
        if c.point_memory and c.obstacles != "tracked":
            m._point_memory[i] = full
        walls = sensing.unseen_walls(m, i, radius)
        if len(walls):
            # the beams the scan lacks, from the known map; not remembered (the next complete
            # scan shows what is there now)
            full = np.vstack([full, crop_points(walls, xy, radius, c.obstacle_voxel)])
        m._crop_cache[i] = (key, full)
    return m._crop_cache[i][1]


def control(m) -> None:
    from chainscout.planning.local import Reference

    sc = m.scenario
    lead = m.n - 1
    spacing = sc.control.tuning().path_vertex_spacing
    waiting = waiting_robots(m)
    for i in range(m.n):
        if faults.repairing(m, i):
            obs = obstacles(m, i)
            cmd = faults.repair_command(m, i, obs)
            out = brake(m, i, cmd, obs)
            if out.v == 0.0 and cmd.v != 0.0:
                # refused a step towards a wall it stands against: turn away from it
                out = faults.escape_turn(m, i, obs)
            m.cmds[i] = out
            continue
        if m.chain.is_monitor(i):
            from chainscout.simulation.mission.supervise import relay_command

            relay = relay_command(m, i)  # a monitor moving to a better place keeps its links
            m.cmds[i] = (
                face_successor(m, i) if relay is None else brake(m, i, relay, obstacles(m, i))
            )
            continue
        if waiting[i]:
            # decided before any controller runs: a waiting robot costs nothing
            m.cmds[i] = stop_command(m, i)
            m.mode_counts["wait"] += 1
            if m.cmds[i].v != 0.0 or m.cmds[i].vy != 0.0:
                # still slowing down: a teammate coming the other way may be right ahead, so
                # the last one-step check applies to its braking step as to any other
                m.cmds[i] = brake(m, i, m.cmds[i], obstacles(m, i))
            continue
        state = m.world.robots[i]
        obs = obstacles(m, i)
        if i == lead:
            path = m.leader_path
            if m.leader_done_status is not None or path is None or len(path) == 0:
                cmd = stop_command(m, i)
            else:
                seg = path_window(path, state.pose.xy, sc.control.path_window, spacing)
                ref = Reference(goal=seg[-1], path=seg if len(seg) >= 2 else None)
                ref = evade.reference(m, i, state, ref, obs)
                res = faults.solved(m, i, "local", m.local[i].command(state, ref, obs))
                m.solve_times.append(res.solve_time_s)
                m.local_status[res.status] = m.local_status.get(res.status, 0) + 1
                if res.status == "replan-requested" and hasattr(m.planner, "abandon_local_goal"):
                    # its recoveries made no progress: the planner chooses again
                    m.planner.abandon_local_goal()
                    m._replan_check = True
                if res.status in ("ok", "goal-reached", "stuck-recovery", faults.FAILED) or not (
                    sc.control.last_step_check
                ):
                    # a recovery turns in place or rejoins the path with its own clearance
                    # check, slowly; pursuing the path at speed instead cut wall corners.
                    # Without the last check below, the controller's own answer (its safe
                    # stop) stands: pursuing the path unchecked could drive into a wall.
                    cmd = res.command
                    m.mode_counts["local"] += 1
                else:
                    # No admissible sample (e.g. the body already inside the controller's
                    # protected radius next to a wall corner) or a replan request: pursue the
                    # planned path, which keeps the planner's clearance; the final one-step
                    # check below still refuses any step into a perceived obstacle, so the
                    # robot turns on the spot until a step leads away from it.
                    m.mode_counts["trail"] += 1
                    cmd = pursue(state.pose.as_array(), seg, m.limits, sc.follow.trail_lookahead)
        else:
            cmd = follow(m, i, state, obs)
        m.cmds[i] = brake(m, i, cmd, obs)
    if sc.control.last_step_check:
        teammates_check(m)
    m._waiting = waiting


def teammates_check(m) -> None:
    """The last check between teammates on their NEW commands: each robot's own check saw the
    others at their last velocities, so two robots braking towards each other could both step
    in. Over the control period, a robot whose step closes on a teammate it would then be
    within ``control.brake_margin`` of turns on the spot instead."""
    if m.n < 2:
        return
    sc = m.scenario
    P = m.true_poses()
    nxt = np.array([kin_step(P[i], m.cmds[i].as_array(), m.dt_control, m.limits.model)
                    for i in range(m.n)])  # fmt: skip
    reach = 2.0 * sc.team.radius + sc.control.brake_margin
    for i in range(m.n):
        c = m.cmds[i]
        if c.v == 0.0 and c.vy == 0.0:
            continue
        others = np.delete(np.arange(m.n), i)
        d_now = np.hypot(*(P[others, :2] - P[i, :2]).T)
        d_next = np.hypot(*(nxt[others, :2] - nxt[i, :2]).T)
        # its own step closes on them: measured against where they stand now
        closer = np.hypot(*(P[others, :2] - nxt[i, :2]).T) < d_now
        if np.any((d_next < reach) & (d_next < d_now) & closer):
            m.mode_counts["brake"] += 1
            m.cmds[i] = Command(0.0, c.omega, 0.0)


def waiting_robots(m) -> list[bool]:
    """A moving robot whose moving follower fell more than ``control.max_gap`` behind, or out
    of line of sight on the known map, waits (brakes) so the convoy stays compact and in
    mutual view; otherwise the chain would break when the laggard becomes a monitor."""
    P = m.true_poses()
    gap = m.scenario.control.max_gap
    out = [False] * m.n
    for j in range(1, m.n):
        if m.chain.is_monitor(j) or m.chain.is_monitor(j - 1):
            continue
        # also wait while out of the known-map sight of the robot behind: it may stop and
        # become a monitor at any moment, and then it must see this robot
        out[j] = math.hypot(*(P[j, :2] - P[j - 1, :2])) > gap or not m._los(P[j - 1, :2], P[j, :2])
    return out


def face_successor(m, i: int) -> Command:
    """A monitor stands where it stopped but turns on the spot (within its yaw-rate and
    yaw-acceleration limits) to keep the robot it watches, ``i + 1``, in the middle of its
    field of view: Eq. 23 then binds only while the successor moves faster than it can turn."""
    j = m.chain.successor(i)  # i + 1 unless the chain was repaired around a lost robot
    if j is None:
        return Command.stop()
    P = m.true_poses()
    d = P[j, :2] - P[i, :2]
    err = wrap_angle(math.atan2(d[1], d[0]) - P[i, 2])
    lim = m.limits
    w_now = m.world.robots[i].omega
    w = float(np.clip(2.0 * err, -lim.omega_max, lim.omega_max))
    dw = lim.alpha_max * m.dt_control
    return Command(0.0, float(np.clip(w, w_now - dw, w_now + dw)), 0.0)


def stop_command(m, i: int) -> Command:
    """Brake at the acceleration limit (and stop turning)."""
    from chainscout.planning.local.base import brake, command_of, controls_of

    u = controls_of(m.world.robots[i], m.limits.model)
    return command_of(brake(u, m.limits, m.dt), m.limits.model)


def follow(m, i: int, state: State, obs) -> Command:
    """Convoy following: track the virtual robot, rigid (Eq. 2) or on the predecessor's trail.

    Rigid: the virtual robot is Eq. 2 of the predecessor's estimated pose with the follower's
    offset (``m.rigid_offsets``), and the follower law tracks it with the predecessor as its
    reference robot. Trail: the virtual robot (Eq. 2, ``d_LV = team.spacing`` straight behind)
    is taken along the trail that robot ``i`` has recorded of its predecessor's estimated
    positions, at arc length ``spacing`` behind it, heading along the trail: where the
    predecessor turned a corner, the follower turns the same corner instead of cutting it. The
    follower law then receives a reference robot placed ``spacing`` ahead of that point along its
    heading, moving with the predecessor's odometry, so its own virtual robot is exactly the trail
    point. Which of the two, or how far between them: :func:`formation_weight`.
    """
    sc = m.scenario
    j = i + 1
    # the breadcrumbs plus where the predecessor is now
    pred = estimate.predecessor_estimate(m, i)
    trail = np.vstack([m.est_trails[i], pred[None, :2]])
    virt, k_virt = trail_virtual(trail, sc.team.spacing)
    lead_true = m.world.robots[j]
    w = formation_weight(m, i, pred, lead_true.v, state.pose.xy)
    if w == 1.0:
        offset = m.rigid_offsets[i]
        goal = virtual_pose_of(pred, offset)
        lead_state = State(Pose2D(*pred), lead_true.v, lead_true.omega, lead_true.vy)
    else:
        # on the trail, or on the way between the trail and the rigid place: a reference robot
        # spacing ahead of that virtual robot, as on the trail
        goal = (
            virt
            if w == 0.0
            else blended_virtual(virt, virtual_pose_of(pred, m.rigid_offsets[i]), w)
        )
        offset = m.offset
        ref_pose = compose(goal, np.array([sc.team.spacing, 0.0, 0.0]))
        lead_state = State(Pose2D(*ref_pose), lead_true.v, lead_true.omega, lead_true.vy)
    res = m.followers[i].command(state, lead_state, m.cmds[j], offset, m.dt_control, obs.points)
    res = faults.solved(m, i, "follower", res)
    m.follower_status[res.status] = m.follower_status.get(res.status, 0) + 1
    cmd = res.command
    far = math.hypot(*(goal[:2] - state.pose.xy)) > sc.follow.tolerance
    # A unicycle tracking law cannot close a lateral gap to a standing reference ("leader-slow"):
    # then the local controller drives to the virtual robot instead.
    law_ok = (res.status != "leader-slow" or not far) and res.status != faults.FAILED
    if law_ok and rollout_clear(m, i, cmd, obs):
        m.mode_counts["follower-law"] += 1
        return cmd
    if not far:
        return stop_command(m, i)
    me = state.pose.xy
    # the predecessor's trail from where the follower is up to its virtual robot
    upto = np.vstack([trail[: k_virt + 1], virt[None, :2]]) if k_virt >= 0 else virt[None, :2]
    k_me = int(np.argmin(np.hypot(*(upto - me).T)))
    spacing = sc.control.tuning().path_vertex_spacing
    seg = path_window(upto[k_me:], me, sc.control.path_window, spacing)
    from chainscout.planning.local import Reference

    if w == 1.0:
        # the room test saw the way from the predecessor to the virtual robot free: go straight
        ref = Reference(goal=goal[:2])
    else:
        ref = Reference(goal=goal[:2], path=seg if len(seg) >= 2 else None)
    res = faults.solved(m, i, "local", m.local[i].command(state, ref, obs))
    m.local_status[res.status] = m.local_status.get(res.status, 0) + 1
    if res.status == faults.FAILED:
        return res.command  # a braking stop
    # any motion counts, backwards or (mecanum) sideways too
    if res.status in ("ok", "goal-reached") and math.hypot(res.command.v, res.command.vy) >= 0.02:
        m.mode_counts["local"] += 1
        return res.command
    # The local controller is stuck (local minimum, recovery, no admissible sample) while
    # the predecessor went on: drive along its trail, which a robot of the same size has just
    # travelled; the final one-step check still stops any step into a perceived obstacle.
    if w > 0.0 and sc.control.formation == "auto":
        # stuck on the way to the rigid place: no room for this follower, back to the column
        st = m.formation_state[i]
        m.formation_state[i] = SwitchState(TRAIL, 0.0, st.weight)
    m.mode_counts["trail"] += 1
    return pursue(state.pose.as_array(), seg, m.limits, sc.follow.trail_lookahead)


def rollout_clear(m, i: int, cmd: Command, obs) -> bool:
    sc = m.scenario
    T = sc.follow.rollout_steps
    p = m.world.pose(i).as_array()
    u = np.tile(
        [cmd.v, cmd.omega] if m.limits.model == "unicycle" else [cmd.v, cmd.vy, cmd.omega],
        (1, T, 1),
    )
    traj = rollout(p, u, m.dt, m.limits.model)[0, :, :2]
    need = sc.team.radius + sc.control.clearance
    if obs.n_points:
        d = np.hypot(
            traj[:, None, 0] - obs.points[None, :, 0], traj[:, None, 1] - obs.points[None, :, 1]
        )
        if d.min() < need:
            return False
    if obs.n_discs:
        c = obs.disc_centers_at(m.dt * np.arange(1, T + 1))
        d = np.hypot(traj[:, None, 0] - c[..., 0], traj[:, None, 1] - c[..., 1]) - obs.radii[None]
        if d.min() < sc.team.radius + sc.team.safety_margin:
            return False
    return True


def brake(m, i: int, cmd: Command, obs) -> Command:
    """Turn on the spot instead of stepping into a perceived obstacle or teammate (unless
    ``control.last_step_check`` is off). The command holds for the whole control period
    (``control.every_steps`` simulation steps), so every step of it is checked: the body
    after each must not come within ``control.brake_margin`` of what it closes on."""
    if not m.scenario.control.last_step_check:
        return cmd
    r = m.scenario.team.radius
    p = m.world.pose(i).as_array()
    steps = m.scenario.control.every_steps
    u = [cmd.v, cmd.omega] if m.limits.model == "unicycle" else [cmd.v, cmd.vy, cmd.omega]
    nxt = rollout(p, np.tile(u, (1, steps, 1)), m.dt, m.limits.model)[0, :, :2]  # (S, 2)
    margin = m.scenario.control.brake_margin
    worse = False
    if obs.n_points:
        d_now = np.hypot(*(obs.points - p[:2]).T)
        d_next = np.linalg.norm(obs.points[None] - nxt[:, None], axis=2)
        worse |= bool(np.any((d_next < r + margin) & (d_next < d_now)))
    if obs.n_discs:
        c_next = obs.disc_centers_at(m.dt * np.arange(1, steps + 1))  # (S, K, 2)
        d_now = np.hypot(*(obs.centers - p[:2]).T) - obs.radii
        d_next = np.linalg.norm(c_next - nxt[:, None], axis=2) - obs.radii
        worse |= bool(np.any((d_next < r + margin) & (d_next < d_now)))
    if worse:
        m.mode_counts["brake"] += 1
        return Command(0.0, cmd.omega, 0.0)
    return cmd


def update_trails(m) -> None:
    """Each moving follower records its predecessor's estimated position every
    ``follow.trail_spacing`` (keeping ``follow.trail_keep`` breadcrumbs)."""
    f = m.scenario.follow
    for i in range(m.n - 1):
        if m.chain.is_monitor(i):
            continue
        p = estimate.predecessor_estimate(m, i)[:2]
        tr = m.est_trails[i]
        if math.hypot(*(p - tr[-1])) >= f.trail_spacing:
            tr.append(p.copy())
            if len(tr) > f.trail_keep:
                del tr[0]
