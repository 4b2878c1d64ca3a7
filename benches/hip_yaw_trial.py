"""A trial outside the walker's model: the physics replay of a walk with a hip yaw joint added to
each leg, the legs solved again frame by frame so that no foot turns about the vertical (a five-joint
leg cannot pitch a foot without turning it while its hip is rolled; docs/HUMAN.md, "The trunk
turns"). Prints the replay's report for the walk as planned and for the walk with hip yaw.

    IZIMAN_SIM_KEEP=1 iziman sim DIR        # prints "kept KEPT": the model, the plan, the replay
    PYTHON benches/hip_yaw_trial.py KEPT     # PYTHON: the MuJoCo Python iziman sim installed

`KEPT/model.xml` may have a waist yaw joint (a walk whose trunk turns) or not. Writes
`KEPT/model_hip_yaw.xml` and `KEPT/plan_hip_yaw.json` beside them.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np


def with_hip_yaw(xml):
    """The model with a yaw joint about the vertical at each hip, before its roll, and its servo."""
    for side in ("l", "r"):
        xml = xml.replace(f'<joint name="{side}_hip_roll"', f'<joint name="{side}_hip_yaw" axis="0 0 1"/>\n'
                          f'        <joint name="{side}_hip_roll"', 1)
        xml = xml.replace(f'<position name="{side}_hip_roll"', f'<position name="{side}_hip_yaw" joint="{side}_hip_yaw"/>\n'
                          f'    <position name="{side}_hip_roll"', 1)
    return xml


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def main():
    kept = Path(sys.argv[1])
    xml = (kept / "model.xml").read_text()
    plan = json.loads((kept / "plan.json").read_text())
    m0 = mujoco.MjModel.from_xml_path(str(kept / "model.xml"))
    d0 = mujoco.MjData(m0)
    (kept / "model_hip_yaw.xml").write_text(with_hip_yaw(xml))
    m1 = mujoco.MjModel.from_xml_path(str(kept / "model_hip_yaw.xml"))
    d1 = mujoco.MjData(m1)
    q0 = np.array(plan["qpos"])
    first = q0.shape[1] - 10  # the legs' first qpos entry: after the base and the waist, if any
    legs = [m1.jnt_qposadr[m1.joint(f"{s}_hip_yaw").id] for s in ("l", "r")]
    dofs = [m1.jnt_dofadr[m1.joint(f"{s}_hip_yaw").id] for s in ("l", "r")]
    feet0 = [m0.body("l_foot").id, m0.body("r_foot").id]
    feet1 = [m1.body("l_foot").id, m1.body("r_foot").id]
    sites = [(m0.site("l_heel").id, m0.site("l_toe").id), (m0.site("r_heel").id, m0.site("r_toe").id)]
    q1 = np.zeros((len(q0), m1.nq))
    turned = 0.0
    for k, q in enumerate(q0):
        q1[k, :first] = q[:first]
        for leg in range(2):
            q1[k, legs[leg] + 1:legs[leg] + 6] = q[first + 5 * leg:first + 5 * leg + 5]
        d0.qpos[:] = q
        mujoco.mj_kinematics(m0, d0)
        for leg in range(2):
            rot, pos = d0.xmat[feet0[leg]].reshape(3, 3), d0.xpos[feet0[leg]].copy()
            yaw = math.atan2(rot[1, 0], rot[0, 0])
            turned = max(turned, abs(yaw))
            heel, toe = d0.site_xpos[sites[leg][0]], d0.site_xpos[sites[leg][1]]
            # The foot turned back about the end it stands on (about its ankle in the air or flat).
            pivot = toe if toe[2] < 1e-6 < heel[2] else heel if heel[2] < 1e-6 < toe[2] else pos
            want_rot, want_pos = rz(-yaw) @ rot, pivot + rz(-yaw) @ (pos - pivot)
            cols = list(range(dofs[leg], dofs[leg] + 6))
            for _ in range(30):
                d1.qpos[:] = q1[k]
                mujoco.mj_fwdPosition(m1, d1)
                err_rot = want_rot @ d1.xmat[feet1[leg]].reshape(3, 3).T
                quat, vel = np.zeros(4), np.zeros(3)
                mujoco.mju_mat2Quat(quat, err_rot.flatten())
                mujoco.mju_quat2Vel(vel, quat, 1.0)
                err = np.concatenate([want_pos - d1.xpos[feet1[leg]], vel])
                if np.abs(err).max() < 1e-12:
                    break
                jp, jr = np.zeros((3, m1.nv)), np.zeros((3, m1.nv))
                mujoco.mj_jacBody(m1, d1, jp, jr, feet1[leg])
                q1[k, legs[leg]:legs[leg] + 6] += np.linalg.solve(np.vstack([jp[:, cols], jr[:, cols]]), err)
    (kept / "plan_hip_yaw.json").write_text(json.dumps({**plan, "qpos": q1.tolist()}))
    yaws = np.degrees(q1[:, legs])
    print(f"planned feet turn up to {math.degrees(turned):.2f} deg; hip yaw {yaws.min():.2f} to {yaws.max():.2f} deg")
    for name, model, plan_file in (("as planned", "model.xml", "plan.json"), ("with hip yaw", "model_hip_yaw.xml", "plan_hip_yaw.json")):
        out = subprocess.run([sys.executable, str(kept / "replay.py"), str(kept / model), str(kept / plan_file)],
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout)
        print(f"{name}: upright {r['upright']}, slip {100 * r['max_slip_foot_lengths']:.2f} % of a foot length "
              f"at {r['max_slip_at']}, COM rms {r['com_rms_error_m']:.4f} m")


if __name__ == "__main__":
    main()
