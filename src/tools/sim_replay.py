"""Plays a planned walk in MuJoCo and reports whether the walker stays upright.

Run by `iziman sim` (which writes the model and the plan and installs MuJoCo on first use):

    python sim_replay.py MODEL.xml PLAN.json

The joints are servoed to the plan (PD) with the plan's own inverse-dynamics torques fed forward;
nothing else balances the walker. The feed-forward is `mj_inverse` along the planned motion with
the contacts off; the wrench the floating base would need is shared among the soles that the plan
says support (weighted least squares), and the joint torques are what remains once those ground
wrenches act. Prints one JSON document.
"""

import json
import math
import sys

import mujoco
import numpy as np

# Gravity, m/s²: the model's (`<option gravity>`, the walk's own), set once the model is loaded.
G = 9.81
# A sole carries weight when its floor contacts push at least this share of the body's weight
# (`iziman sim --loaded`, the plan's `loaded`).
LOADED = 0.05
# In double support the ankles share the moments the soles' forces leave by weighted least
# squares, each sole weighted by this plus its share of the force. With equal weights (the
# replay before 2026-12-25, sixth session) a sole the load was only reaching took half the
# moments; it could not carry them, pitched and rocked as it landed, and its corners moved up to a
# millimetre at a few per cent of the body's weight (docs/PHYSICS.md, "Who carries the moments").
MOMENT_WEIGHT_FLOOR = 1.0
# A sole corner touches the floor when it is within this much of it (m, at 1.75 m; scaled with the
# body): the soft contacts let a loaded corner sink a fraction of a millimetre.
TOUCH = 1e-4
# The sole's bottom corners in the foot's frame (x forward, y left), in `sole_corners`'s order.
CORNERS = ((1, 1), (1, -1), (-1, 1), (-1, -1))


def sole_corners(model, data, geom):
    """The four bottom corners of a box sole in the world, in the order of `CORNERS`."""
    ctr, rot, size = data.geom_xpos[geom], data.geom_xmat[geom].reshape(3, 3), model.geom_size[geom]
    return [ctr + rot @ np.array([sx * size[0], sy * size[1], -size[2]]) for sx, sy in CORNERS]


def corner_name(leg, corner):
    """A sole corner by its place on the foot: toe or heel, outer (away from the other foot) or
    inner."""
    sx, sy = CORNERS[corner]
    return ("toe" if sx > 0 else "heel") + (" outer" if (sy > 0) == (leg == 0) else " inner")


def hermite(q, dt):
    """Per-frame tangents of a C1 cubic through the frames (zero at both ends: the walker stands)."""
    m = np.zeros_like(q)
    m[1:-1] = (q[2:] - q[:-2]) / (2.0 * dt)
    return m


def sample(q, m, dt, t):
    """Position, velocity and acceleration of the cubic Hermite curve at time t."""
    n = len(q)
    if t >= (n - 1) * dt:
        return q[-1], np.zeros_like(q[-1]), np.zeros_like(q[-1])
    i = int(t / dt)
    s = t / dt - i
    p0, p1, m0, m1 = q[i], q[i + 1], m[i] * dt, m[i + 1] * dt
    s2, s3 = s * s, s * s * s
    pos = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * m1
    vel = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * m0 + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * m1) / dt
    acc = ((12 * s - 6) * p0 + (6 * s - 4) * m0 + (-12 * s + 6) * p1 + (6 * s - 2) * m1) / (dt * dt)
    return pos, vel, acc


def grounded_ends(soles, leg):
    """The ends (0 heel, 1 toe) of `leg`'s sole that the plan puts on the ground: both for a flat
    sole, one for a sole rolling on its heel or toe (`soles`: the planned heel and toe points)."""
    return [end for end in range(2) if abs(soles[2 * leg + end][2]) <= 1e-6] or [0, 1]


def ground_torques(model, d, f, support, soles, feet, sites, zmp, jacp, jacr):
    """The joint torques of the ground wrenches that carry the floating base's share `f[:6]` of the
    inverse dynamics. One supporting sole takes the whole wrench. Two share the force by where the
    planned ZMP lies between them (as their pressure would), and the moments that remain go to
    the ankles by weighted least squares, each sole's weight one plus its share of the force
    (`MOMENT_WEIGHT_FLOOR`): a sole the load is just reaching takes a third of them, one carrying
    the whole load two thirds. A sole the plan rolls on its heel or toe (`soles`: the planned
    heel and toe points) is loaded at that edge and gives no moment about it."""
    js, centres, edge = [], [], []
    for leg in range(2):
        if support[leg]:
            down = grounded_ends(soles, leg)
            point = sum(d.site_xpos[sites[leg][end]] for end in down) / len(down)
            mujoco.mj_jac(model, d, jacp, jacr, point, feet[leg])
            js.append(np.vstack([jacp, jacr]).copy())
            centres.append(point[:2].copy())
            edge.append(len(down) == 1)
    if not js:
        return np.zeros(model.nv - 6)
    if len(js) == 1:
        w = [np.linalg.solve(js[0][:, :6].T, f[:6])]
    else:
        axis = centres[1] - centres[0]
        alpha = float(np.clip(np.dot(np.asarray(zmp) - centres[0], axis) / max(np.dot(axis, axis), 1e-12), 0.0, 1.0))
        force = f[:3]
        forces = [(1.0 - alpha) * force, alpha * force]
        rest = f[:6] - sum(j[:, :6].T[:, :3] @ fo for j, fo in zip(js, forces))
        a = np.hstack([j[:, :6].T[:, 3:] for j in js])
        # An edge carries no moment about itself (the world y axis, across the foot).
        for i in range(2):
            if edge[i]:
                a[:, 3 * i + 1] = 0.0
        scale = np.repeat(np.sqrt(np.array([1.0 - alpha, alpha]) + MOMENT_WEIGHT_FLOOR), 3)
        moments = scale * np.linalg.lstsq(a * scale, rest, rcond=None)[0]
        w = [np.concatenate([forces[i], moments[3 * i : 3 * i + 3]]) for i in range(2)]
    out = np.zeros(model.nv - 6)
    for j, wi in zip(js, w):
        out += j[:, 6:].T @ wi
    return out


def hull(points):
    """The convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return lower[:-1] + upper[:-1]


def outside(poly, p):
    """How far the point p lies outside the convex polygon poly, m (negative: inside, by that much)."""
    if len(poly) == 1:
        return math.dist(poly[0], p)
    edges = list(zip(poly, poly[1:] + poly[:1])) if len(poly) > 2 else [(poly[0], poly[1]), (poly[1], poly[0])]
    signed, nearest = -math.inf, math.inf
    for a, b in edges:
        ex, ey = b[0] - a[0], b[1] - a[1]
        length = math.hypot(ex, ey)
        # Outward normal of a counter-clockwise edge.
        signed = max(signed, ((p[0] - a[0]) * ey - (p[1] - a[1]) * ex) / length)
        s = max(0.0, min(1.0, ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (length * length)))
        nearest = min(nearest, math.dist(p, (a[0] + s * ex, a[1] + s * ey)))
    return nearest if signed > 0.0 else signed


def support_polygon(soles, support, breadth):
    """The planned support of a frame: the corners of every supporting sole's grounded ends (both
    for a flat sole, one for a sole rolling on its heel or toe), `breadth` the half breadths."""
    corners = []
    for leg in range(2):
        if not support[leg]:
            continue
        for e in (soles[2 * leg + end] for end in grounded_ends(soles, leg)):
            corners += [(e[0], e[1] - breadth[leg]), (e[0], e[1] + breadth[leg])]
    return hull(corners)


def inverse_at(inv_model, inv, q, tangents, dt, t):
    """Runs the inverse dynamics (`inv`, contacts off) along the reference at time t; returns the
    reference position."""
    ref, vref, aref = sample(q, tangents, dt, t)
    inv.qpos[:] = ref
    inv.qvel[:] = to_qvel(inv_model, vref)
    inv.qacc[:] = to_qvel(inv_model, aref)
    mujoco.mj_inverse(inv_model, inv)
    return ref


def needed_cop(inv, ref):
    """Where the ground must push for the planned motion: the centre of pressure of the wrench
    that the floating base needs (mj_inverse with the contacts off has just run on `inv` at
    `ref`); None when that wrench pulls (the ground can only push)."""
    f = inv.qfrc_inverse
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, ref[3:7])
    force, moment = f[0:3], rot.reshape(3, 3) @ f[3:6]
    o = ref[0:3]
    if force[2] <= 0.0:
        return None
    x = o[0] - (moment[1] + o[2] * force[0]) / force[2]
    y = o[1] + (moment[0] - o[2] * force[1]) / force[2]
    return (float(x), float(y))


def free_moment(inv, ref, cop):
    """The moment about the vertical through the needed centre of pressure `cop` that the ground
    must give the planned motion (the "free moment": only the soles' friction can give it; a
    walker without hip yaw joints or arms cannot answer it otherwise), N m."""
    f = inv.qfrc_inverse
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, ref[3:7])
    force, moment = f[0:3], rot.reshape(3, 3) @ f[3:6]
    rx, ry = cop[0] - ref[0], cop[1] - ref[1]
    return float(moment[2] - (rx * force[1] - ry * force[0]))


def demand(inv_model, inv, q, tangents, dt, plan, breadth, step):
    """The plan's own dynamic feasibility, before any simulation: at every timestep of the replay,
    the centre of pressure the planned motion needs (from its inverse dynamics) against the support
    the plan gives that frame. Open-loop playback cannot keep a motion whose needed centre of
    pressure leaves its support: the soles would have to pull or push beyond their edges. Also the
    largest free moment (`free_moment`) the motion needs, and when."""
    n = len(q)
    turn, turn_t = 0.0, None
    steps = int(round((n - 1) * dt / step))
    frames_out, pulls, worst, worst_t, first_t = set(), set(), -math.inf, None, None
    polygons = [support_polygon(plan["soles"][k], plan["support"][k], breadth) for k in range(n)]
    for s in range(steps + 1):
        t = s * step
        k = min(int(round(t / dt)), n - 1)
        ref = inverse_at(inv_model, inv, q, tangents, dt, t)
        cop = needed_cop(inv, ref)
        if cop is None:
            pulls.add(k)
            first_t = t if first_t is None else first_t
            continue
        tz = abs(free_moment(inv, ref, cop))
        if tz > turn:
            turn, turn_t = tz, t
        d = outside(polygons[k], cop)
        if d > worst:
            worst, worst_t = d, t
        if d > 0.0:
            frames_out.add(k)
            first_t = t if first_t is None else first_t
    return {
        "needed_cop_outside_frames": len(frames_out | pulls),
        "needed_cop_pull_frames": len(pulls),
        "needed_cop_max_outside_m": worst if worst > -math.inf else None,
        "needed_cop_worst_s": worst_t,
        "needed_cop_first_outside_s": first_t,
        "needed_free_moment_max_nm": turn,
        "needed_free_moment_max_bw_h": turn / (plan["mass"] * G * plan["height"]),
        "needed_free_moment_worst_s": turn_t,
    }


def to_qvel(model, v):
    """A qpos-shaped rate (base position, constant quaternion, joints) as a qvel (nv)."""
    out = np.zeros(model.nv)
    out[0:3] = v[0:3]
    out[6:] = v[7:]
    return out


def main():
    global G, LOADED
    model = mujoco.MjModel.from_xml_path(sys.argv[1])
    G = -float(model.opt.gravity[2])
    plan = json.load(open(sys.argv[2]))
    LOADED = float(plan.get("loaded", LOADED))
    dt = plan["dt"]
    q = np.array(plan["qpos"], dtype=float)
    support = plan["support"]
    com_plan = np.array(plan["com"], dtype=float)
    zmp_plan = plan["zmp"]
    h, mass, fl = plan["height"], plan["mass"], plan["foot_length"]
    n = len(q)
    tangents = hermite(q, dt)

    data = mujoco.MjData(model)
    inv_model = mujoco.MjModel.from_xml_path(sys.argv[1])
    inv_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    inv = mujoco.MjData(inv_model)
    feet = [model.body("l_foot").id, model.body("r_foot").id]
    soles = [model.geom("l_sole").id, model.geom("r_sole").id]
    sites = [(model.site("l_heel").id, model.site("l_toe").id), (model.site("r_heel").id, model.site("r_toe").id)]
    pelvis = model.body("pelvis").id
    floor = model.geom("floor").id

    # The model's servos: position actuators (kp) on every joint, joint damping (kd, integrated
    # implicitly). The feed-forward is mj_inverse's, which already holds the damping of the planned
    # velocity (qfrc_inverse = M qacc + bias - passive): it is not added a second time.
    kp = float(model.actuator_gainprm[0][0])
    kd = float(model.dof_damping[6])

    data.qpos[:] = q[0]
    mujoco.mj_forward(model, data)
    # The model reproduces the plan's points: the largest distance between a sole site and the
    # planned heel or toe, over every frame.
    model_error = 0.0
    check = mujoco.MjData(model)
    for k in range(n):
        check.qpos[:] = q[k]
        mujoco.mj_kinematics(model, check)
        planned = plan["soles"][k]
        for leg_i in range(2):
            for end in range(2):
                d = np.linalg.norm(check.site_xpos[sites[leg_i][end]] - np.array(planned[2 * leg_i + end]))
                model_error = max(model_error, d)

    step = model.opt.timestep
    breadth = [float(model.geom_size[g][1]) for g in soles]
    feasibility = demand(inv_model, inv, q, tangents, dt, plan, breadth, step)
    hold = 1.0 * math.sqrt(h / 1.75)
    t_end = (n - 1) * dt + hold
    steps = int(round(t_end / step))
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    fallen_at = None
    com_err, zmp_err, energy = [], [], 0.0
    slip_start = [[None] * 4, [None] * 4]
    # Per leg and sole corner: where it was at the last timestep it touched with its foot loaded,
    # and how far it has slid over such timesteps in this support; whether the foot has carried
    # weight in this support, and whether every corner is up now.
    slide_last = [[None] * 4, [None] * 4]
    slide = [[np.zeros(2) for _ in range(4)] for _ in range(2)]
    bearing, aloft = [False, False], [False, False]
    max_slide, slide_at, bounces = 0.0, None, 0
    touched = [[False, False], [False, False]]
    max_slip, slip_at = 0.0, None
    touch = TOUCH * h / 1.75
    touchdown_err = 0.0
    next_frame = 0
    force = np.zeros(6)
    for s in range(steps + 1):
        t = s * step
        k = min(int(round(t / dt)), n - 1)
        # Feed-forward: inverse dynamics without contacts, the base's wrench taken by the soles.
        ref = inverse_at(inv_model, inv, q, tangents, dt, t)
        f = inv.qfrc_inverse.copy()
        tau_ff = f[6:] - ground_torques(inv_model, inv, f, support[k], plan["soles"][k], feet, sites, zmp_plan[k], jacp, jacr)
        data.ctrl[:] = ref[7:]
        data.qfrc_applied[6:] = tau_ff
        # The joints' own torque: feed-forward and servo (the damping is the joint's, not theirs).
        tau = tau_ff + kp * (ref[7:] - data.qpos[7:])
        energy += float(tau @ tau) * step

        # Stance-foot slip, at every timestep: how far a sole's contact travels while its foot
        # carries weight (at least LOADED of the body's), from where it first touched the floor
        # in this support. The contact is the sole's four bottom corners (where the floor pushes
        # on a box), each while it touches the floor (within `touch` of it): a corner in the air,
        # still landing or already lifting, is not slipping, and a foot that turns on the floor
        # (about a vertical axis, or on one edge) moves its corners although its mid-edge points
        # may stay.
        loads = [0.0, 0.0]
        for c in range(data.ncon):
            con = data.contact[c]
            for leg_i in range(2):
                if soles[leg_i] in (con.geom1, con.geom2):
                    mujoco.mj_contactForce(model, data, c, force)
                    loads[leg_i] += force[0]
        #
        # What part of that is sliding: each corner's moves summed (as vectors) over the timesteps
        # it touched the floor at both ends with its foot loaded. A foot that bounces as it lands
        # (every corner up again after it carried weight, counted in `touchdown_bounces`), or
        # skims the floor unloaded, and touches again elsewhere has moved from where it first
        # touched without sliding on the floor.
        for leg_i in range(2):
            if not support[k][leg_i]:
                slip_start[leg_i] = [None] * 4
                slide_last[leg_i], slide[leg_i] = [None] * 4, [np.zeros(2) for _ in range(4)]
                bearing[leg_i], aloft[leg_i] = False, False
                continue
            corners = sole_corners(model, data, soles[leg_i])
            loaded = loads[leg_i] >= LOADED * mass * G
            up = all(p[2] > touch for p in corners)
            if up and bearing[leg_i] and not aloft[leg_i]:
                # Where it lands again, against the plan, is a touchdown error too.
                bounces += 1
                touched[leg_i] = [False, False]
            aloft[leg_i] = up
            for corner, p in enumerate(corners):
                last = slide_last[leg_i][corner]
                slide_last[leg_i][corner] = p[:2].copy() if loaded and p[2] <= touch else None
                if last is not None and slide_last[leg_i][corner] is not None:
                    slide[leg_i][corner] += p[:2] - last
                    d = float(np.linalg.norm(slide[leg_i][corner]))
                    if d > max_slide:
                        max_slide = d
                        slide_at = {"t_s": round(t, 4), "leg": ["left", "right"][leg_i],
                                    "corner": corner_name(leg_i, corner), "load_share": loads[leg_i] / (mass * G)}
            if not loaded:
                continue
            for corner, p in enumerate(corners):
                if p[2] > touch:
                    continue
                bearing[leg_i] = True
                if slip_start[leg_i][corner] is None:
                    slip_start[leg_i][corner] = p[:2].copy()
                d = float(np.linalg.norm(p[:2] - slip_start[leg_i][corner]))
                if d > max_slip:
                    max_slip = d
                    slip_at = {"t_s": round(t, 4), "leg": ["left", "right"][leg_i],
                               "corner": corner_name(leg_i, corner), "load_share": loads[leg_i] / (mass * G)}
        # Observations at each planned frame.
        if k >= next_frame and t <= (n - 1) * dt + 1e-12:
            next_frame = k + 1
            com = data.subtree_com[pelvis]
            com_err.append(float(np.linalg.norm(com - com_plan[k])))
            fz, cop = 0.0, np.zeros(2)
            for c in range(data.ncon):
                con = data.contact[c]
                if floor not in (con.geom1, con.geom2):
                    continue
                mujoco.mj_contactForce(model, data, c, force)
                fz += force[0]
                cop += force[0] * con.pos[:2]
            if fz > 1e-9 * mass * G:
                zmp_err.append(float(np.linalg.norm(cop / fz - np.array(plan["zmp"][k]))))
            # Where each planned grounded end (mid-edge site) first carried weight against the
            # plan's sole: the touchdown error, a tracking error.
            for leg_i in range(2):
                for end in range(2):
                    planned = np.array(plan["soles"][k][2 * leg_i + end])
                    on_ground = support[k][leg_i] and abs(planned[2]) <= 1e-6
                    if on_ground and loads[leg_i] >= LOADED * mass * G:
                        if not touched[leg_i][end]:
                            touched[leg_i][end] = True
                            here = data.site_xpos[sites[leg_i][end]]
                            touchdown_err = max(touchdown_err, float(np.linalg.norm(here[:2] - planned[:2])))
                    elif not on_ground:
                        touched[leg_i][end] = False

        # Upright: trunk within 30° of upright (the plan's), pelvis above 60 % of its planned height.
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, data.xmat[pelvis][8]))))
        if tilt > 30.0 or data.qpos[2] < 0.6 * ref[2] or not np.all(np.isfinite(data.qpos)):
            fallen_at = t
            break
        mujoco.mj_step(model, data)

    final = np.linalg.norm(data.qpos[:2] - q[-1][:2])
    report = {
        "upright": fallen_at is None,
        "fall_time_s": fallen_at,
        "planned_s": (n - 1) * dt,
        "simulated_s": (min(steps, s) * step),
        "model_error_m": model_error,
        "com_rms_error_m": float(np.sqrt(np.mean(np.square(com_err)))) if com_err else None,
        "com_max_error_m": max(com_err) if com_err else None,
        "final_pelvis_error_m": float(final),
        "final_pelvis_error_h": float(final / h),
        "max_slip_m": max_slip,
        "max_slip_foot_lengths": max_slip / fl,
        "max_slip_at": slip_at,
        "max_slide_m": max_slide,
        "max_slide_foot_lengths": max_slide / fl,
        "max_slide_at": slide_at,
        "touchdown_bounces": bounces,
        "max_touchdown_error_m": touchdown_err,
        "max_touchdown_error_foot_lengths": touchdown_err / fl,
        "zmp_rms_error_m": float(np.sqrt(np.mean(np.square(zmp_err)))) if zmp_err else None,
        "torque_energy": energy,
        **feasibility,
        "timestep_s": step,
        "kp": kp,
        "kd": kd,
        "mujoco": mujoco.__version__,
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
