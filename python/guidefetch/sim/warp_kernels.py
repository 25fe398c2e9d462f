"""Warp kernels of the ``warp`` backend: the CPU controllers (``sim/controllers.py``,
``sim/backend_cpu.py``) transcribed one-to-one, plus snapshot assembly: one thread per world,
except ``control_tick``, which has one per (world, robot).

Imported only by :mod:`guidefetch.sim.backend_warp` after warp is known to be importable.
Controller state is float64 (as on the CPU: route arc length accumulates ~60 000 increments of
1.1 mm); physics state is mujoco_warp's float32. Every kernel reads the packed command row
``cmd (nworld, NCMD)`` and does nothing for inactive worlds except the freeze kernel's hold.

Mirrored functions (keep in step with their CPU counterparts):

- :func:`route_sample`       ``RouteTable.sample`` (segment search, heading blend around waypoints)
- :func:`control_tick`       ``RouteTransport.advance`` (in-place turning, speed, offset) for both
                             robots, ``ScriptedGait.targets``, ``controllers.arm_targets`` (smoothstep
                             stage/lift, linear approach along the line, jaw law, fault flags),
                             and the first half of ``CpuBackend._sync`` (capture of the carried pose)
- :func:`_tick_end`          the second half of ``CpuBackend._sync`` (object imposed on the end
                             effector, velocity zeroed) and the frozen-row repeat of inactive worlds

- :func:`_snapshot_row`      ``CpuBackend.tick``'s snapshot rows. The device model has no sensors:
                             the row reads the step's kinematics (``xpos``, ``xquat``,
                             ``site_xpos``), the pad contacts flagged by :func:`pad_contacts`, and
                             the separation computed by :func:`box_box_distance`
- :func:`_rigid_row`         ``stepping.rigid_rows``: the rows of worlds advanced without physics

Launches per tick: ``control_tick``; per substep ``k`` ``substep_begin`` (snapshot row ``k - 1``,
root poses of ``k``), the physics step and ``pad_contacts``; ``tick_finish`` (last row, object
sync, frozen rows, anchors); ``advance_clock`` (one clock per world). A tick that steps no world
(event stepping outside every window) runs the same launches without the physics steps.
"""
from __future__ import annotations

import math

import warp as wp

# packed command row (one float64 H2D copy per tick): see WarpBackend._pack_commands
# CMD_ACTIVE: the world advances this tick; CMD_PHYS: ... and the physics steps it (event stepping
# leaves it out outside the manipulation window: rows are then rigid transforms of its anchor row)
CMD_MODE0, CMD_MODE1, CMD_ROUTE0, CMD_ROUTE1, CMD_EL0, CMD_EL1, CMD_ACTIVE, CMD_SYNC, CMD_PHYS = range(9)
NCMD = 9

# executor mode codes (docs/ARCHITECTURE.md)
M_NAVIGATE, M_MOVE, M_STAGE, M_APPROACH, M_CLOSE, M_LIFT, M_HOLD, M_CARRY, M_DONE = 1, 2, 3, 4, 5, 6, 7, 8, 10

# arm keyframe slots in ``arm_key (nworld, NKEY, 6)`` (controllers.K_*; asserted equal in backend_warp):
# stow, stage, the approach line's NSEG + 1 points from pregrasp to grasp, lift
NSEG = 4
K_STOW, K_STAGE, K_PREGRASP = 0, 1, 2
NSEG_F = wp.constant(wp.float64(NSEG))
K_GRASP = K_PREGRASP + NSEG
K_LIFT = K_GRASP + 1
NKEY = K_LIFT + 1

# controller parameters ``par`` (float64) -- WarpBackend._params writes them in this order
(P_SPEED0, P_SPEED1, P_BLEND, P_YAWRATE, P_TURNTOL, P_DT, P_ROOTZ0, P_ROOTZ1, P_STRIDE, P_THIGH_AMP,
 P_CALF_AMP, P_STAGE_S, P_APPROACH_S, P_LIFT_S, P_CLOSE_S, P_JAW_OPEN, P_JAW_CLOSED, P_FAULT_OPEN,
 P_SEP_CUTOFF, P_PARK_DZ, P_OBJ_QADR) = range(21)
NPAR = 21

# snapshot columns (guidefetch._core.SNAPSHOT_FIELDS; asserted against it in backend_warp)
F_TIME, F_GX, F_GY, F_FX, F_FY, F_GPROG, F_FPROG, F_STATOR, F_JAW = range(9)
F_OBJ, F_OBJQ, F_SEP, F_EE, F_REF = 9, 12, 16, 17, 20

# model ids ``kid`` (int32) read by the snapshot kernels -- WarpBackend writes them in this order:
# the cup body (xbody: object_pos/quat; the contact sensors' body2), the end-effector and
# grasp-reference sites, the two root bodies, the gripper's two sides (the stator and mover bodies)
KID_OBJ, KID_EE, KID_REF, KID_GROOT, KID_FROOT, KID_STATOR, KID_JAW = range(7)
NKID = 7


@wp.func
def wrap_angle(x: wp.float64) -> wp.float64:
    """``np.angle(np.exp(1j * x))``."""
    return wp.atan2(wp.sin(x), wp.cos(x))


@wp.func
def smooth01(u: wp.float64) -> wp.float64:
    v = wp.clamp(u, wp.float64(0.0), wp.float64(1.0))
    return v * v * (wp.float64(3.0) - wp.float64(2.0) * v)


@wp.func
def route_sample(wpts: wp.array4d[wp.float64], cum: wp.array3d[wp.float64],
                 count: wp.array2d[wp.int32], length: wp.array2d[wp.float64],
                 w: int, r: int, s_in: wp.float64, blend: wp.float64) -> wp.vec3d:
    """(x, y, heading) at arc length ``s_in`` on route ``r`` of world ``w`` (RouteTable.sample)."""
    W = cum.shape[2]  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
    L = length[w, r]
    s = wp.clamp(s_in, wp.float64(0.0), L)
    last_seg = wp.max(count[w, r] - 2, 0)
    n_le = int(0)
    for j in range(W):
        if cum[w, r, j] <= s:
            n_le += 1
    seg = wp.clamp(n_le - 1, 0, last_seg)
    ax = wpts[w, r, seg, 0]
    ay = wpts[w, r, seg, 1]
    bx = wpts[w, r, seg + 1, 0]
    by = wpts[w, r, seg + 1, 1]
    c0 = cum[w, r, seg]
    c1 = cum[w, r, seg + 1]
    t = wp.float64(1.0)
    if c1 > c0:
        t = (s - c0) / wp.max(c1 - c0, wp.float64(1e-12))
    px = ax + t * (bx - ax)
    py = ay + t * (by - ay)
    yaw = wp.atan2(by - ay, bx - ax)
    nxt = wp.min(seg + 1, last_seg)
    dx2 = wpts[w, r, nxt + 1, 0] - bx
    dy2 = wpts[w, r, nxt + 1, 1] - by
    if wp.sqrt(dx2 * dx2 + dy2 * dy2) > wp.float64(1e-9) and nxt > seg:
        yaw2 = wp.atan2(dy2, dx2)
        to_end = c1 - s
        u = wp.clamp(wp.float64(1.0) - to_end / wp.max(blend, wp.float64(1e-9)), wp.float64(0.0),
                     wp.float64(1.0)) * wp.float64(0.5)
        yaw = yaw + u * wrap_angle(yaw2 - yaw)
    return wp.vec3d(px, py, yaw)


@wp.func
def quat_mul64(a: wp.vec4d, b: wp.vec4d) -> wp.vec4d:
    """(w, x, y, z) product, as ``controllers.quat_mul``."""
    return wp.vec4d(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@wp.func
def yaw_quat64(yaw: wp.float64) -> wp.vec4d:
    h = yaw * wp.float64(0.5)
    return wp.vec4d(wp.cos(h), wp.float64(0.0), wp.float64(0.0), wp.sin(h))


@wp.kernel
def control_tick(
    cmd: wp.array2d[wp.float64], par: wp.array[wp.float64],
    wpts: wp.array4d[wp.float64], cum: wp.array3d[wp.float64],
    count: wp.array2d[wp.int32], length: wp.array2d[wp.float64],
    offset: wp.array3d[wp.float64],           # (nworld, 2 robots, 2)
    stand_q: wp.array2d[wp.float64],          # (2 robots, 3) hip thigh calf
    leg_phase: wp.array[wp.float64],          # (4,) legs in actuator order
    leg_act: wp.array2d[wp.int32],            # (2 robots, 12)
    arm_act: wp.array[wp.int32], jaw_act: int,
    arm_key: wp.array3d[wp.float64],          # (nworld, NKEY, 6)
    snap: wp.array3d[wp.float64],             # previous tick's rows (sync capture)
    nsub: int,
    # transport / gait / sync state (in-out)
    t_route: wp.array2d[wp.int32], t_s: wp.array2d[wp.float64],
    t_xy: wp.array3d[wp.float64], t_yaw: wp.array2d[wp.float64],
    travelled: wp.array2d[wp.float64], phase: wp.array2d[wp.float64],
    was_sync: wp.array[wp.int32], sync_rel: wp.array2d[wp.float64],
    sync_q: wp.array2d[wp.float64],
    was_active: wp.array[wp.int32], frozen_qpos: wp.array2d[wp.float32],
    qpos: wp.array2d[wp.float32],
    # outputs
    mocap_seq: wp.array3d[wp.float64],        # (nworld, nsub, 2 robots * 7): pos(3) quat(4)
    progress: wp.array3d[wp.float64],         # (nworld, nsub, 2)
    ctrl: wp.array2d[wp.float32],
):
    # one thread per (world, robot): rb 0 the guider, rb 1 the fetcher (and its arm and the sync)
    w, rb = wp.tid()  # type: ignore[misc]  # warp's stubs type tid() as int; a 2-d launch gives a pair
    active = cmd[w, CMD_ACTIVE] > wp.float64(0.5)
    phys = active and cmd[w, CMD_PHYS] > wp.float64(0.5)
    if rb == 0:
        if not phys and was_active[w] != 0:  # freeze the state reached at the end of the last stepped tick
            for j in range(qpos.shape[1]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
                frozen_qpos[w, j] = qpos[w, j]
            was_active[w] = 0
        elif phys and was_active[w] == 0:   # stepped again: _apply_roots restores the frozen state first
            was_active[w] = 2
    if not active:
        return
    dt = par[P_DT]
    blend = par[P_BLEND]
    rate = par[P_YAWRATE]
    tol = par[P_TURNTOL]

    # --- object sync capture (CpuBackend._sync, "new" branch): previous tick's last row, yaw_prev
    # (the fetcher's thread, before it moves the fetcher's yaw below)
    # (physics ticks only, as CpuBackend._sync: a world advanced without physics is carried by its rows)
    sync = cmd[w, CMD_SYNC] > wp.float64(0.5)
    if rb == 1 and phys and sync and was_sync[w] == 0:
        last = nsub - 1
        yp = t_yaw[w, 1]
        rx = snap[w, last, F_OBJ + 0] - snap[w, last, F_EE + 0]
        ry = snap[w, last, F_OBJ + 1] - snap[w, last, F_EE + 1]
        c = wp.cos(-yp)
        s_ = wp.sin(-yp)
        sync_rel[w, 0] = c * rx - s_ * ry
        sync_rel[w, 1] = s_ * rx + c * ry
        sync_rel[w, 2] = snap[w, last, F_OBJ + 2] - snap[w, last, F_EE + 2]
        oq = wp.vec4d(snap[w, last, F_OBJQ + 0], snap[w, last, F_OBJQ + 1], snap[w, last, F_OBJQ + 2],
                      snap[w, last, F_OBJQ + 3])
        q = quat_mul64(yaw_quat64(-yp), oq)
        for j in range(4):
            sync_q[w, j] = q[j]
    if rb == 1 and phys:
        if sync:
            was_sync[w] = 1
        else:
            was_sync[w] = 0

    # --- route transport + gait of this thread's robot (RouteTransport.advance, ScriptedGait.targets)
    mode = int(cmd[w, CMD_MODE0 + rb])
    route = int(cmd[w, CMD_ROUTE0 + rb])
    speed = par[P_SPEED0 + rb]
    root_z = par[P_ROOTZ0 + rb]
    moving = (mode == M_NAVIGATE or mode == M_MOVE or mode == M_CARRY) and route >= 0
    if moving and route != t_route[w, rb]:
        t_s[w, rb] = wp.float64(0.0)
    if moving:
        t_route[w, rb] = route
    x0 = t_xy[w, rb, 0]
    y0 = t_xy[w, rb, 1]
    x = x0
    y = y0
    cur = t_yaw[w, rb]
    s = t_s[w, rb]
    r = t_route[w, rb]
    L = wp.float64(1.0)
    if moving:
        L = length[w, r]
    for k in range(nsub):
        prog = wp.float64(1.0)
        if moving:
            hd = route_sample(wpts, cum, count, length, w, r, s, blend)
            err = wrap_angle(hd[2] - cur)
            turning = wp.abs(err) > tol
            cur = cur + wp.clamp(err, -rate * dt, rate * dt)
            if not turning:
                s = wp.min(s + speed * dt, L)
            ps = route_sample(wpts, cum, count, length, w, r, s, blend)
            if not turning:
                cur = ps[2]
            x = ps[0] + offset[w, rb, 0]
            y = ps[1] + offset[w, rb, 1]
            prog = s / wp.max(L, wp.float64(1e-12))
        progress[w, k, rb] = prog
        base = rb * 7
        mocap_seq[w, k, base + 0] = x
        mocap_seq[w, k, base + 1] = y
        mocap_seq[w, k, base + 2] = root_z
        q = yaw_quat64(cur)
        for j in range(4):
            mocap_seq[w, k, base + 3 + j] = q[j]
    if moving:
        t_s[w, rb] = s
    t_xy[w, rb, 0] = x
    t_xy[w, rb, 1] = y
    t_yaw[w, rb] = cur
    step = wp.sqrt((x - x0) * (x - x0) + (y - y0) * (y - y0))
    travelled[w, rb] = travelled[w, rb] + step
    # gait: phase advances with distance; trot only while the root moved this tick
    two_pi = wp.float64(2.0 * math.pi)
    ph0 = wp.mod(phase[w, rb] + two_pi * step / par[P_STRIDE], two_pi)
    if ph0 < wp.float64(0.0):
        ph0 = ph0 + two_pi
    phase[w, rb] = ph0
    mv = wp.float64(0.0)
    if step > wp.float64(0.0):
        mv = wp.float64(1.0)
    for leg in range(4):
        ph = ph0 + leg_phase[leg]
        sn = wp.sin(ph)
        ctrl[w, leg_act[rb, leg * 3 + 0]] = wp.float32(stand_q[rb, 0])
        ctrl[w, leg_act[rb, leg * 3 + 1]] = wp.float32(stand_q[rb, 1] + mv * par[P_THIGH_AMP] * sn)
        ctrl[w, leg_act[rb, leg * 3 + 2]] = wp.float32(stand_q[rb, 2] - mv * par[P_CALF_AMP] * wp.max(sn, wp.float64(0.0)))

    if rb == 0:
        return
    # --- arm keyframes and jaw law (controllers.arm_targets)
    fm = int(cmd[w, CMD_MODE1])
    el = cmd[w, CMD_EL1]
    src = K_STOW
    dst = K_STOW
    u = wp.float64(0.0)
    if fm == M_STAGE:
        src = K_STOW
        dst = K_STAGE
        u = smooth01(el / wp.max(par[P_STAGE_S], wp.float64(1e-9)))
    elif fm == M_APPROACH:
        half = wp.float64(0.5) * par[P_APPROACH_S]
        if el < half:
            src = K_STAGE
            dst = K_PREGRASP
            u = wp.clamp(el / half, wp.float64(0.0), wp.float64(1.0))
        else:
            v = wp.clamp((el - half) / half, wp.float64(0.0), wp.float64(1.0)) * NSEG_F
            seg = wp.min(wp.int32(v), NSEG - 1)  # type: ignore[type-var]  # NSEG_F is a wp.constant
            src = K_PREGRASP + seg  # type: ignore[operator]
            dst = src + 1
            u = v - wp.float64(seg)
    elif fm == M_CLOSE:
        src = K_GRASP
        dst = K_GRASP
    elif fm == M_LIFT:
        src = K_GRASP
        dst = K_LIFT
        u = smooth01(el / wp.max(par[P_LIFT_S], wp.float64(1e-9)))
    elif fm == M_HOLD or fm == M_CARRY or fm == M_DONE:
        src = K_LIFT
        dst = K_LIFT
    for j in range(6):
        q0 = arm_key[w, src, j]
        ctrl[w, arm_act[j]] = wp.float32(q0 + u * (arm_key[w, dst, j] - q0))
    g = par[P_JAW_OPEN]
    if fm == M_CLOSE:
        uc = smooth01(el / par[P_CLOSE_S])
        g = par[P_JAW_OPEN] + uc * (par[P_JAW_CLOSED] - par[P_JAW_OPEN])
    elif fm == M_LIFT or fm == M_HOLD or fm == M_CARRY or fm == M_DONE:
        g = par[P_JAW_CLOSED]
    if par[P_FAULT_OPEN] > wp.float64(0.5):
        g = par[P_JAW_OPEN]
    ctrl[w, jaw_act] = wp.float32(g)


# --- separation: exact signed distance between two boxes (the CPU ``separation`` sensor) ---------
# The device model carries no distance sensor: mujoco_warp would send its mesh-box pair through
# the convex CCD kernel (GJK, and EPA while the cup rests 0.1 mm into the support) in every world
# and every substep. The snapshot kernels compute the same quantity here instead, in float64 from
# the step's geom poses: separated boxes by brute force over their features (8 + 8 corners against
# the other box, 12 x 12 edge pairs), overlapping boxes as minus the smallest overlap over the 15
# separating axes (their penetration depth, which is what MuJoCo's EPA returns), cut off as the
# sensor is (``min(d, cutoff)``).

@wp.func
def _box_axis(R: wp.mat33d, i: int) -> wp.vec3d:
    return wp.vec3d(R[0, i], R[1, i], R[2, i])


@wp.func
def _point_box_dist(p: wp.vec3d, c: wp.vec3d, R: wp.mat33d, h: wp.vec3d) -> wp.float64:
    loc = wp.transpose(R) @ (p - c)  # type: ignore[operator]  # warp's stubs lack float64 vector/matrix arithmetic
    q = wp.vec3d(wp.clamp(loc[0], -h[0], h[0]), wp.clamp(loc[1], -h[1], h[1]), wp.clamp(loc[2], -h[2], h[2]))
    return wp.length(loc - q)


@wp.func
def _seg_seg_dist(p1: wp.vec3d, q1: wp.vec3d, p2: wp.vec3d, q2: wp.vec3d) -> wp.float64:
    """Closest distance of two segments of non-zero length (Ericson, Real-Time Collision
    Detection, 5.1.9)."""
    d1 = q1 - p1  # type: ignore[operator]  # warp's stubs lack float64 vector/matrix arithmetic
    d2 = q2 - p2  # type: ignore[operator]  # warp's stubs lack float64 vector/matrix arithmetic
    r = p1 - p2  # type: ignore[operator]  # warp's stubs lack float64 vector/matrix arithmetic
    a = wp.dot(d1, d1)
    e = wp.dot(d2, d2)
    f = wp.dot(d2, r)
    c = wp.dot(d1, r)
    b = wp.dot(d1, d2)
    den = a * e - b * b
    s = wp.float64(0.0)
    if den > wp.float64(1e-18) * a * e:
        s = wp.clamp((b * f - c * e) / den, wp.float64(0.0), wp.float64(1.0))
    t = (b * s + f) / e
    if t < wp.float64(0.0):
        t = wp.float64(0.0)
        s = wp.clamp(-c / a, wp.float64(0.0), wp.float64(1.0))
    elif t > wp.float64(1.0):
        t = wp.float64(1.0)
        s = wp.clamp((b - c) / a, wp.float64(0.0), wp.float64(1.0))
    return wp.length((p1 + d1 * s) - (p2 + d2 * t))


@wp.func
def _edge_start(e: int) -> int:
    """First corner of box edge ``e`` (0..11): edge ``e`` runs along axis ``e // 4``; ``e % 4``
    picks the signs of the other two axes."""
    i = e // 4
    j = e % 4
    return ((j & 1) << ((i + 1) % 3)) | (((j >> 1) & 1) << ((i + 2) % 3))


@wp.func
def _corner(c: wp.vec3d, R: wp.mat33d, h: wp.vec3d, v: int) -> wp.vec3d:
    """Corner ``v`` (bits: sign of each local axis) of a box."""
    sx = wp.float64(1.0) if (v & 1) != 0 else wp.float64(-1.0)
    sy = wp.float64(1.0) if (v & 2) != 0 else wp.float64(-1.0)
    sz = wp.float64(1.0) if (v & 4) != 0 else wp.float64(-1.0)
    return c + R @ wp.vec3d(sx * h[0], sy * h[1], sz * h[2])  # type: ignore[operator]  # warp's stubs lack float64 vector/matrix arithmetic


@wp.func
def box_box_distance(ca: wp.vec3d, Ra: wp.mat33d, ha: wp.vec3d,
                     cb: wp.vec3d, Rb: wp.mat33d, hb: wp.vec3d, cutoff: wp.float64) -> wp.float64:
    """Signed distance of two boxes (centre, rotation with the box axes as columns, half sizes):
    > 0 apart, < 0 the penetration depth; ``min(d, cutoff)``."""
    # loop bounds are variables so that warp emits real loops: unrolled (literal bounds up to 16),
    # the 144 inlined edge pairs, in two kernels, take NVRTC many minutes to compile
    n_axes, n_corners, n_edges = int(15), int(8), int(12)
    dc = cb - ca  # type: ignore[operator]  # warp's stubs lack float64 vector/matrix arithmetic
    min_ov = wp.float64(1e30)
    sep = wp.float64(-1e30)          # largest separation along a tested axis (a lower bound)
    for ax in range(n_axes):
        L = wp.vec3d()
        if ax < 3:
            L = _box_axis(Ra, ax)
        elif ax < 6:
            L = _box_axis(Rb, ax - 3)
        else:
            L = wp.cross(_box_axis(Ra, (ax - 6) // 3), _box_axis(Rb, (ax - 6) % 3))  # type: ignore[assignment]  # warp's stubs lack float64 vector/matrix arithmetic
            n = wp.length(L)  # type: ignore[call-overload]  # warp's stubs lack float64 vector/matrix arithmetic
            if n < wp.float64(1e-9):
                continue                # parallel edges: covered by the face axes
            L = L / n
        ra = wp.float64(0.0)
        rb = wp.float64(0.0)
        for i in range(3):
            ra += ha[i] * wp.abs(wp.dot(_box_axis(Ra, i), L))  # type: ignore[call-overload]  # warp's stubs lack float64 vector/matrix arithmetic
            rb += hb[i] * wp.abs(wp.dot(_box_axis(Rb, i), L))  # type: ignore[call-overload]  # warp's stubs lack float64 vector/matrix arithmetic
        ov = ra + rb - wp.abs(wp.dot(dc, L))  # type: ignore[call-overload]  # warp's stubs lack float64 vector/matrix arithmetic
        min_ov = wp.min(min_ov, ov)
        sep = wp.max(sep, -ov)
    if min_ov >= wp.float64(0.0):
        return wp.min(-min_ov, cutoff)
    if sep >= cutoff:
        return cutoff                   # the true distance is at least the axis separation
    d = wp.float64(1e30)
    for v in range(n_corners):
        d = wp.min(d, _point_box_dist(_corner(ca, Ra, ha, v), cb, Rb, hb))
        d = wp.min(d, _point_box_dist(_corner(cb, Rb, hb, v), ca, Ra, ha))
    # the 12 edges of a box: along axis i, between corners v and v | (1 << i) with bit i of v clear
    for ea in range(n_edges):
        ia = ea // 4
        va = _edge_start(ea)
        pa = _corner(ca, Ra, ha, va)
        qa = _corner(ca, Ra, ha, va | (1 << ia))
        for eb in range(n_edges):
            ib = eb // 4
            vb = _edge_start(eb)
            d = wp.min(d, _seg_seg_dist(pa, qa, _corner(cb, Rb, hb, vb), _corner(cb, Rb, hb, vb | (1 << ib))))
    return wp.min(d, cutoff)


@wp.func
def _apply_roots(w: int, k: int, cmd: wp.array2d[wp.float64], mocap_seq: wp.array3d[wp.float64],
                 mocap_id: wp.array[wp.int32], frozen_qpos: wp.array2d[wp.float32],
                 qpos: wp.array2d[wp.float32], qvel: wp.array2d[wp.float32],
                 mocap_pos: wp.array2d[wp.vec3], mocap_quat: wp.array2d[wp.quat], par: wp.array[wp.float64],
                 was_active: wp.array[wp.int32], frozen_qvel: wp.array2d[wp.float32],
                 frozen_qacc: wp.array2d[wp.float32], qacc_warmstart: wp.array2d[wp.float32]):
    """Substep ``k``'s root poses (active worlds); hold frozen worlds at rest, parked out of
    contact (``P_PARK_DZ`` > 0): both robot roots ``dz`` and the cup ``2 dz`` above their final
    poses, so a finished world makes no contacts and costs its batch no collision or solver work
    (the CPU backend does not step finished worlds at all). Nothing reads a finished world's
    physics state: its snapshot rows repeat its last active row. Event stepping holds the worlds
    outside their manipulation window the same way (their rows are computed, ``_rigid_row``); a
    world stepped again resumes from the state it was frozen in (``was_active`` 2): positions,
    velocities and the solver's warm start, as its last stepped tick left them."""
    if cmd[w, CMD_ACTIVE] > wp.float64(0.5) and cmd[w, CMD_PHYS] > wp.float64(0.5):
        if k == 0 and was_active[w] == 2:
            for j in range(qpos.shape[1]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
                qpos[w, j] = frozen_qpos[w, j]
            for j in range(qvel.shape[1]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
                qvel[w, j] = frozen_qvel[w, j]
                qacc_warmstart[w, j] = frozen_qacc[w, j]
            was_active[w] = 1
        for rb in range(2):
            b = rb * 7
            mid = mocap_id[rb]
            mocap_pos[w, mid] = wp.vec3(wp.float32(mocap_seq[w, k, b + 0]), wp.float32(mocap_seq[w, k, b + 1]),
                                        wp.float32(mocap_seq[w, k, b + 2]))
            mocap_quat[w, mid] = wp.quat(wp.float32(mocap_seq[w, k, b + 3]), wp.float32(mocap_seq[w, k, b + 4]),
                                         wp.float32(mocap_seq[w, k, b + 5]), wp.float32(mocap_seq[w, k, b + 6]))
    else:
        for j in range(qpos.shape[1]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
            qpos[w, j] = frozen_qpos[w, j]
        for j in range(qvel.shape[1]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
            qvel[w, j] = wp.float32(0.0)
        dz = par[P_PARK_DZ]
        if dz > wp.float64(0.0):
            oz = int(par[P_OBJ_QADR]) + 2
            qpos[w, oz] = frozen_qpos[w, oz] + wp.float32(wp.float64(2.0) * dz)
            for rb in range(2):
                mid = mocap_id[rb]
                p = mocap_pos[w, mid]
                mocap_pos[w, mid] = wp.vec3(p[0], p[1], wp.float32(par[P_ROOTZ0 + rb] + dz))


@wp.func
def _geom_box(w: int, g: int, geom_xpos: wp.array2d[wp.vec3], geom_xmat: wp.array2d[wp.mat33]):
    p = geom_xpos[w, g]
    R = geom_xmat[w, g]
    return wp.vec3d(wp.float64(p[0]), wp.float64(p[1]), wp.float64(p[2])), wp.mat33d(
        wp.float64(R[0, 0]), wp.float64(R[0, 1]), wp.float64(R[0, 2]),
        wp.float64(R[1, 0]), wp.float64(R[1, 1]), wp.float64(R[1, 2]),
        wp.float64(R[2, 0]), wp.float64(R[2, 1]), wp.float64(R[2, 2]))


@wp.func
def separation(w: int, geom_xpos: wp.array2d[wp.vec3], geom_xmat: wp.array2d[wp.mat33],
               sep_geom: wp.array[wp.int32], sep_half: wp.array2d[wp.vec3d], cutoff: wp.float64) -> wp.float64:
    """World ``w``'s separation (object base box against the pickup support box) from the geom
    poses of the step just taken -- the kinematics its sensors saw."""
    ca, Ra = _geom_box(w, sep_geom[0], geom_xpos, geom_xmat)
    cb, Rb = _geom_box(w, sep_geom[1], geom_xpos, geom_xmat)
    return box_box_distance(ca, Ra, sep_half[w, 0], cb, Rb, sep_half[w, 1], cutoff)


@wp.kernel
def separation_now(geom_xpos: wp.array2d[wp.vec3], geom_xmat: wp.array2d[wp.mat33], sep_geom: wp.array[wp.int32],
                   sep_half: wp.array2d[wp.vec3d], par: wp.array[wp.float64], out: wp.array[wp.float64]):
    """Every world's separation from the current geom poses (tests, diagnostics)."""
    w = wp.tid()
    out[w] = separation(w, geom_xpos, geom_xmat, sep_geom, sep_half, par[P_SEP_CUTOFF])


@wp.func
def _rigid_row(w: int, k: int, cmd: wp.array2d[wp.float64], mocap_seq: wp.array3d[wp.float64],
               progress: wp.array3d[wp.float64], anchor: wp.array2d[wp.float64], anchor_yaw: wp.array[wp.float64],
               snap: wp.array3d[wp.float64]):
    """Row ``k`` of a world advanced without physics (``stepping.rigid_rows``): its anchor row (the
    last simulated one) with substep ``k``'s roots and route progress; the end effector, and once
    synchronized the cup and its grasp reference, moved rigidly with the fetcher's root. Root
    positions pass through float32, as the physics rows read them from the mocap bodies."""
    for f in range(snap.shape[2]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
        snap[w, k, f] = anchor[w, f]
    gx = wp.float64(wp.float32(mocap_seq[w, k, 0]))
    gy = wp.float64(wp.float32(mocap_seq[w, k, 1]))
    fx = wp.float64(wp.float32(mocap_seq[w, k, 7]))
    fy = wp.float64(wp.float32(mocap_seq[w, k, 8]))
    snap[w, k, F_GX] = gx
    snap[w, k, F_GY] = gy
    snap[w, k, F_FX] = fx
    snap[w, k, F_FY] = fy
    snap[w, k, F_GPROG] = progress[w, k, 0]
    snap[w, k, F_FPROG] = progress[w, k, 1]
    yaw = wp.float64(2.0) * wp.atan2(mocap_seq[w, k, 13], mocap_seq[w, k, 10])
    dyaw = yaw - anchor_yaw[w]
    c = wp.cos(dyaw)
    s = wp.sin(dyaw)
    ax = anchor[w, F_FX]
    ay = anchor[w, F_FY]
    nmoved = 1
    if cmd[w, CMD_SYNC] > wp.float64(0.5):
        nmoved = 3
    for i in range(nmoved):
        f = F_EE
        if i == 1:
            f = F_OBJ
        elif i == 2:
            f = F_REF
        rx = anchor[w, f] - ax
        ry = anchor[w, f + 1] - ay
        snap[w, k, f] = fx + c * rx - s * ry
        snap[w, k, f + 1] = fy + s * rx + c * ry
    if nmoved == 3:
        q = quat_mul64(yaw_quat64(dyaw), wp.vec4d(anchor[w, F_OBJQ], anchor[w, F_OBJQ + 1], anchor[w, F_OBJQ + 2],
                                                  anchor[w, F_OBJQ + 3]))
        for j in range(4):
            snap[w, k, F_OBJQ + j] = q[j]


@wp.func
def _snapshot_row(w: int, k: int, cmd: wp.array2d[wp.float64], xpos: wp.array2d[wp.vec3],
                  xquat: wp.array2d[wp.quat], site_xpos: wp.array2d[wp.vec3], kid: wp.array[wp.int32],
                  pad: wp.array2d[wp.int32], geom_xpos: wp.array2d[wp.vec3], geom_xmat: wp.array2d[wp.mat33],
                  sep_geom: wp.array[wp.int32], sep_half: wp.array2d[wp.vec3d], progress: wp.array3d[wp.float64],
                  clock: wp.array[wp.float64], par: wp.array[wp.float64], snap: wp.array3d[wp.float64],
                  mocap_seq: wp.array3d[wp.float64], anchor: wp.array2d[wp.float64],
                  anchor_yaw: wp.array[wp.float64]):
    """Row ``k`` of the tick's snapshot from the kinematics and contacts of substep ``k`` -- what
    the CPU backend's sensors read there (CpuBackend.tick; the sensors are listed in
    ``sim/model.py``): frame positions and the cup's orientation straight from ``xpos`` /
    ``xquat`` / ``site_xpos``, the pad contacts from :func:`pad_contacts`, the separation from the
    step's geom poses (:func:`separation`); worlds advanced without physics get
    :func:`_rigid_row`. Then the pad flags are cleared for the next step."""
    if cmd[w, CMD_ACTIVE] > wp.float64(0.5) and cmd[w, CMD_PHYS] < wp.float64(0.5):
        _rigid_row(w, k, cmd, mocap_seq, progress, anchor, anchor_yaw, snap)
        snap[w, k, F_TIME] = clock[w] + par[P_DT] * wp.float64(k + 1)
    elif cmd[w, CMD_ACTIVE] > wp.float64(0.5):
        snap[w, k, F_TIME] = clock[w] + par[P_DT] * wp.float64(k + 1)
        g = xpos[w, kid[KID_GROOT]]
        f = xpos[w, kid[KID_FROOT]]
        snap[w, k, F_GX] = wp.float64(g[0])
        snap[w, k, F_GY] = wp.float64(g[1])
        snap[w, k, F_FX] = wp.float64(f[0])
        snap[w, k, F_FY] = wp.float64(f[1])
        snap[w, k, F_GPROG] = progress[w, k, 0]
        snap[w, k, F_FPROG] = progress[w, k, 1]
        snap[w, k, F_STATOR] = wp.float64(pad[w, 0])
        snap[w, k, F_JAW] = wp.float64(pad[w, 1])
        o = xpos[w, kid[KID_OBJ]]
        e = site_xpos[w, kid[KID_EE]]
        r = site_xpos[w, kid[KID_REF]]
        q = xquat[w, kid[KID_OBJ]]
        for j in range(3):
            snap[w, k, F_OBJ + j] = wp.float64(o[j])
            snap[w, k, F_EE + j] = wp.float64(e[j])
            snap[w, k, F_REF + j] = wp.float64(r[j])
        for j in range(4):
            snap[w, k, F_OBJQ + j] = wp.float64(q[j])
        snap[w, k, F_SEP] = separation(w, geom_xpos, geom_xmat, sep_geom, sep_half, par[P_SEP_CUTOFF])
    pad[w, 0] = 0
    pad[w, 1] = 0


@wp.kernel
def pad_contacts(nacon: wp.array[wp.int32], contact_geom: wp.array[wp.vec2i], contact_worldid: wp.array[wp.int32],
                 contact_type: wp.array[wp.int32], geom_bodyid: wp.array[wp.int32], kid: wp.array[wp.int32],
                 constraint_bit: int, pad: wp.array2d[wp.int32]):
    """After a physics step, one thread per contact slot: flag ``pad[w, side] = 1`` when a
    constraint contact involves a geom of that gripper side's body (side 0 the stator, 1 the
    mover) and a geom of the cup body -- the CPU backend's ``contact`` sensors (body1 = side,
    body2 = cup, ``found`` > 0), as mujoco_warp's own contact sensor matches them
    (sensor._contact_match: constraint contacts, either order)."""
    c = wp.tid()
    if c >= nacon[0]:
        return
    if (contact_type[c] & constraint_bit) == 0:
        return
    g = contact_geom[c]
    cup = kid[KID_OBJ]
    if geom_bodyid[g[0]] != cup and geom_bodyid[g[1]] != cup:
        return
    w = contact_worldid[c]
    for side in range(2):
        pb = kid[KID_STATOR + side]
        if geom_bodyid[g[0]] == pb or geom_bodyid[g[1]] == pb:
            pad[w, side] = 1


@wp.func
def _tick_end(w: int, cmd: wp.array2d[wp.float64], t_yaw: wp.array2d[wp.float64],
              sync_rel: wp.array2d[wp.float64], sync_q: wp.array2d[wp.float64],
              obj_qadr: int, obj_dadr: int, nsub: int,
              qpos: wp.array2d[wp.float32], qvel: wp.array2d[wp.float32],
              snap: wp.array3d[wp.float64], anchor: wp.array2d[wp.float64], anchor_yaw: wp.array[wp.float64],
              qacc_warmstart: wp.array2d[wp.float32], frozen_qvel: wp.array2d[wp.float32],
              frozen_qacc: wp.array2d[wp.float32]):
    """Object synchronized to the end effector after the last substep (CpuBackend._sync); frozen
    worlds repeat their last row in every substep row; a world the physics stepped keeps its
    last row as its anchor (``_rigid_row``)."""
    last = nsub - 1
    if cmd[w, CMD_ACTIVE] < wp.float64(0.5):
        for k in range(last):
            for f in range(snap.shape[2]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
                snap[w, k, f] = snap[w, last, f]
        return
    if cmd[w, CMD_PHYS] < wp.float64(0.5):
        return
    for f in range(snap.shape[2]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
        anchor[w, f] = snap[w, last, f]
    anchor_yaw[w] = t_yaw[w, 1]
    if cmd[w, CMD_SYNC] < wp.float64(0.5):
        _keep_dynamics(w, qvel, qacc_warmstart, frozen_qvel, frozen_qacc)
        return
    yaw = t_yaw[w, 1]
    c = wp.cos(yaw)
    s = wp.sin(yaw)
    rx = sync_rel[w, 0]
    ry = sync_rel[w, 1]
    qpos[w, obj_qadr + 0] = wp.float32(snap[w, last, F_EE + 0] + c * rx - s * ry)
    qpos[w, obj_qadr + 1] = wp.float32(snap[w, last, F_EE + 1] + s * rx + c * ry)
    qpos[w, obj_qadr + 2] = wp.float32(snap[w, last, F_EE + 2] + sync_rel[w, 2])
    q = quat_mul64(yaw_quat64(yaw), wp.vec4d(sync_q[w, 0], sync_q[w, 1], sync_q[w, 2], sync_q[w, 3]))
    for j in range(4):
        qpos[w, obj_qadr + 3 + j] = wp.float32(q[j])
    for j in range(6):
        qvel[w, obj_dadr + j] = wp.float32(0.0)
    _keep_dynamics(w, qvel, qacc_warmstart, frozen_qvel, frozen_qacc)


@wp.func
def _keep_dynamics(w: int, qvel: wp.array2d[wp.float32], qacc_warmstart: wp.array2d[wp.float32],
                   frozen_qvel: wp.array2d[wp.float32], frozen_qacc: wp.array2d[wp.float32]):
    """The velocities and warm start a stepped world ends its tick with (restored if it is frozen
    and later stepped again, ``_apply_roots``; its positions are frozen by ``control_tick``)."""
    for j in range(qvel.shape[1]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
        frozen_qvel[w, j] = qvel[w, j]
        frozen_qacc[w, j] = qacc_warmstart[w, j]


@wp.kernel
def substep_begin(cmd: wp.array2d[wp.float64], mocap_seq: wp.array3d[wp.float64],
                  mocap_id: wp.array[wp.int32], k: int, frozen_qpos: wp.array2d[wp.float32],
                  qpos: wp.array2d[wp.float32], qvel: wp.array2d[wp.float32],
                  mocap_pos: wp.array2d[wp.vec3], mocap_quat: wp.array2d[wp.quat],
                  xpos: wp.array2d[wp.vec3], xquat: wp.array2d[wp.quat], site_xpos: wp.array2d[wp.vec3],
                  kid: wp.array[wp.int32], pad: wp.array2d[wp.int32], geom_xpos: wp.array2d[wp.vec3],
                  geom_xmat: wp.array2d[wp.mat33], sep_geom: wp.array[wp.int32], sep_half: wp.array2d[wp.vec3d],
                  progress: wp.array3d[wp.float64],
                  clock: wp.array[wp.float64], par: wp.array[wp.float64], rows_mocap: wp.array3d[wp.float64],
                  anchor: wp.array2d[wp.float64], anchor_yaw: wp.array[wp.float64],
                  was_active: wp.array[wp.int32], frozen_qvel: wp.array2d[wp.float32],
                  frozen_qacc: wp.array2d[wp.float32], qacc_warmstart: wp.array2d[wp.float32],
                  snap: wp.array3d[wp.float64]):
    """Between two physics steps, one launch: snapshot row ``k - 1`` from the sensors of the step
    just taken (none for ``k = 0``), then substep ``k``'s root poses."""
    w = wp.tid()
    if k > 0:
        _snapshot_row(w, k - 1, cmd, xpos, xquat, site_xpos, kid, pad, geom_xpos, geom_xmat, sep_geom, sep_half,
                      progress, clock, par, snap, rows_mocap, anchor, anchor_yaw)
    _apply_roots(w, k, cmd, mocap_seq, mocap_id, frozen_qpos, qpos, qvel, mocap_pos, mocap_quat, par, was_active,
                 frozen_qvel, frozen_qacc, qacc_warmstart)


@wp.kernel
def tick_finish(cmd: wp.array2d[wp.float64], xpos: wp.array2d[wp.vec3], xquat: wp.array2d[wp.quat],
                site_xpos: wp.array2d[wp.vec3], kid: wp.array[wp.int32], pad: wp.array2d[wp.int32], geom_xpos: wp.array2d[wp.vec3], geom_xmat: wp.array2d[wp.mat33], sep_geom: wp.array[wp.int32],
                sep_half: wp.array2d[wp.vec3d], progress: wp.array3d[wp.float64], clock: wp.array[wp.float64], par: wp.array[wp.float64],
                rows_mocap: wp.array3d[wp.float64], anchor: wp.array2d[wp.float64], anchor_yaw: wp.array[wp.float64],
                t_yaw: wp.array2d[wp.float64], sync_rel: wp.array2d[wp.float64], sync_q: wp.array2d[wp.float64],
                obj_qadr: int, obj_dadr: int, nsub: int,
                qpos: wp.array2d[wp.float32], qvel: wp.array2d[wp.float32], snap: wp.array3d[wp.float64],
                qacc_warmstart: wp.array2d[wp.float32], frozen_qvel: wp.array2d[wp.float32],
                frozen_qacc: wp.array2d[wp.float32]):
    """After the last physics step, one launch: its snapshot row, then the tick's end (object
    sync, frozen rows)."""
    w = wp.tid()
    _snapshot_row(w, nsub - 1, cmd, xpos, xquat, site_xpos, kid, pad, geom_xpos, geom_xmat, sep_geom, sep_half,
                  progress, clock, par, snap, rows_mocap, anchor, anchor_yaw)
    _tick_end(w, cmd, t_yaw, sync_rel, sync_q, obj_qadr, obj_dadr, nsub, qpos, qvel, snap, anchor, anchor_yaw,
              qacc_warmstart, frozen_qvel, frozen_qacc)


@wp.kernel
def advance_clock(cmd: wp.array2d[wp.float64], clock: wp.array[wp.float64], par: wp.array[wp.float64], nsub: int):
    """Each world's mission clock, for the worlds advanced this tick: ``time_s = t[-1]`` with
    ``t = time_s + dt * arange(1, nsub + 1)`` (CPU)."""
    w = wp.tid()
    if cmd[w, CMD_ACTIVE] > wp.float64(0.5):
        clock[w] = clock[w] + par[P_DT] * wp.float64(nsub)


@wp.kernel
def settled_anchor(xpos: wp.array2d[wp.vec3], xquat: wp.array2d[wp.quat], site_xpos: wp.array2d[wp.vec3],
                   kid: wp.array[wp.int32], pad: wp.array2d[wp.int32], geom_xpos: wp.array2d[wp.vec3],
                   geom_xmat: wp.array2d[wp.mat33], sep_geom: wp.array[wp.int32], sep_half: wp.array2d[wp.vec3d],
                   progress: wp.array3d[wp.float64], clock: wp.array[wp.float64], par: wp.array[wp.float64],
                   rows_mocap: wp.array3d[wp.float64], anchor: wp.array2d[wp.float64],
                   anchor_yaw: wp.array[wp.float64], t_yaw: wp.array2d[wp.float64],
                   cmd: wp.array2d[wp.float64], snap: wp.array3d[wp.float64], qvel: wp.array2d[wp.float32],
                   qacc_warmstart: wp.array2d[wp.float32], frozen_qvel: wp.array2d[wp.float32],
                   frozen_qacc: wp.array2d[wp.float32]):
    """After stabilization: every world's anchor row from the last settled step (``cmd`` marks every
    world active and stepped; row 0 of ``snap`` is scratch), and its velocities and warm start."""
    w = wp.tid()
    _snapshot_row(w, 0, cmd, xpos, xquat, site_xpos, kid, pad, geom_xpos, geom_xmat, sep_geom, sep_half,
                  progress, clock, par, snap, rows_mocap, anchor, anchor_yaw)
    for f in range(snap.shape[2]):  # type: ignore[attr-defined]  # warp's stubs lack array.shape in kernel code
        anchor[w, f] = snap[w, 0, f]
    anchor_yaw[w] = t_yaw[w, 1]
    _keep_dynamics(w, qvel, qacc_warmstart, frozen_qvel, frozen_qacc)
