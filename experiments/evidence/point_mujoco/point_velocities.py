"""The reference's point (spec/reference.md §1.2) stepped in MuJoCo: do the reset velocities stay?

point.xml is §1.2's model. Each step is the reference's: heading += a1, x,y += 0.2·a0 along the new
heading, qpos written back with the old qvel (set_state), one physics step. Prints, over N resets
(qpos U(±0.1), qvel 0.1·N(0,1)) with uniform random actions, the reset velocities' median size
and what is left of them after t steps. Usage: python3 point_velocities.py [N]
"""
import sys
import mujoco
import numpy as np

N = int(sys.argv[1]) if len(sys.argv) > 1 else 200
m = mujoco.MjModel.from_xml_path(__file__.replace("point_velocities.py", "point.xml"))
d = mujoco.MjData(m)
T = (1, 10, 30, 100, 499)
left = {t: [] for t in T}
v0s, contact = [], []
for ep in range(N):
    rng = np.random.default_rng(ep)
    mujoco.mj_resetData(m, d)
    d.qpos[:] = rng.uniform(-0.1, 0.1, 3)
    d.qvel[:] = 0.1 * rng.standard_normal(3)
    v0 = d.qvel.copy()
    v0s.append(v0)
    mujoco.mj_forward(m, d)
    touching = 0
    for t in range(500):
        a = rng.uniform([-1, -0.25], [1, 0.25])
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        qpos[2] += a[1]
        qpos[0] = np.clip(qpos[0] + np.cos(qpos[2]) * 0.2 * a[0], -100, 100)
        qpos[1] = np.clip(qpos[1] + np.sin(qpos[2]) * 0.2 * a[0], -100, 100)
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d)
        touching += d.ncon > 0
        if t + 1 in left:
            left[t + 1].append(d.qvel.copy())
    contact.append(touching / 500)
v0s = np.array(v0s)
print(f"mujoco {mujoco.__version__}, {N} resets, uniform random actions")
print(f"steps with the floor contact active: median {np.median(contact):.2f}")
print("reset |v|: median vx %.4f vy %.4f vtheta %.4f" % tuple(np.median(np.abs(v0s), axis=0)))
for t in T:
    v = np.array(left[t])
    r = np.abs(v) / np.abs(v0s)
    print(f"after {t:3d} steps: median |v| vx {np.median(np.abs(v[:, 0])):.5f} vy {np.median(np.abs(v[:, 1])):.5f} "
          f"vtheta {np.median(np.abs(v[:, 2])):.5f}; median |v|/|v0| vx {np.median(r[:, 0]):.3f} vy {np.median(r[:, 1]):.3f} "
          f"vtheta {np.median(r[:, 2]):.3f}; corr(vtheta, vtheta0) {np.corrcoef(v[:, 2], v0s[:, 2])[0, 1]:.3f}")
