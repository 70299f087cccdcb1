"""The MuJoCo half of the ant noise probe: how far clipped Gaussian torques move the
reference's ant, to compare with rapier's (`plugins/envs/src/ant.rs`, test
`noise_moves_the_ant_as_far_as_in_mujoco`, which holds this script's numbers).

The model is the reference's ant.xml as docs/reference.md §1.1 gives it (timestep 0.02, RK4,
armature 1, damping 1, capsules of radius 0.08, density 5, gear 1, ctrlrange ±30, frame_skip 5),
on a plane. The probe, as the rapier test does it: start from the XML's init_qpos (torso 0.55,
ankles ±1 rad) at rest, 10 steps with zero torque to settle, then 100 steps of
clip(N(0, sd²), ±30) on every motor; mean ‖Δ(x, y)‖ from the settled position after 10 and after
100 steps, over 20 trials. No maze walls: within 100 noisy steps the ant moves well under one
unit and the nearest wall of Ant Maze's start cell is 4 away.

    pip install mujoco numpy
    python benches/noise_probe_mujoco.py [--trials 20] [--out benches/noise_probe_mujoco.json]
"""
import argparse
import json

import mujoco
import numpy as np

ANT_XML = """
<mujoco model="ant">
  <compiler angle="degree" coordinate="local" inertiafromgeom="true"/>
  <option integrator="RK4" timestep="0.02"/>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="0" condim="3" density="5.0" friction="1 0.5 0.5" margin="0.01"
          solref="0.02 1" solimp="SOLIMP"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="40 40 40" pos="0 0 0" conaffinity="1" condim="3"/>
    <body name="torso" pos="0 0 0.75">
      <geom name="torso_geom" pos="0 0 0" size="0.25" type="sphere"/>
      <joint armature="0" damping="0" limited="false" margin="0.01" name="root" pos="0 0 0" type="free"/>
      <body name="front_left_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 0.2 0.2 0.0" size="0.08" type="capsule"/>
        <body name="aux_1" pos="0.2 0.2 0">
          <joint axis="0 0 1" name="hip_1" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 0.2 0.2 0.0" size="0.08" type="capsule"/>
          <body pos="0.2 0.2 0">
            <joint axis="-1 1 0" name="ankle_1" pos="0.0 0.0 0.0" range="30 70" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 0.4 0.4 0.0" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
      <body name="front_right_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 -0.2 0.2 0.0" size="0.08" type="capsule"/>
        <body name="aux_2" pos="-0.2 0.2 0">
          <joint axis="0 0 1" name="hip_2" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 -0.2 0.2 0.0" size="0.08" type="capsule"/>
          <body pos="-0.2 0.2 0">
            <joint axis="1 1 0" name="ankle_2" pos="0.0 0.0 0.0" range="-70 -30" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 -0.4 0.4 0.0" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
      <body name="back_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 -0.2 -0.2 0.0" size="0.08" type="capsule"/>
        <body name="aux_3" pos="-0.2 -0.2 0">
          <joint axis="0 0 1" name="hip_3" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 -0.2 -0.2 0.0" size="0.08" type="capsule"/>
          <body pos="-0.2 -0.2 0">
            <joint axis="-1 1 0" name="ankle_3" pos="0.0 0.0 0.0" range="-70 -30" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 -0.4 -0.4 0.0" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
      <body name="right_back_leg" pos="0 0 0">
        <geom fromto="0.0 0.0 0.0 0.2 -0.2 0.0" size="0.08" type="capsule"/>
        <body name="aux_4" pos="0.2 -0.2 0">
          <joint axis="0 0 1" name="hip_4" pos="0.0 0.0 0.0" range="-30 30" type="hinge"/>
          <geom fromto="0.0 0.0 0.0 0.2 -0.2 0.0" size="0.08" type="capsule"/>
          <body pos="0.2 -0.2 0">
            <joint axis="1 1 0" name="ankle_4" pos="0.0 0.0 0.0" range="30 70" type="hinge"/>
            <geom fromto="0.0 0.0 0.0 0.4 -0.4 0.0" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="hip_4"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="ankle_4"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="hip_1"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="ankle_1"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="hip_2"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="ankle_2"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="hip_3"/>
    <motor ctrllimited="true" ctrlrange="-30.0 30.0" joint="ankle_3"/>
  </actuator>
</mujoco>
"""

INIT_QPOS = [0, 0, 0.55, 1, 0, 0, 0, 0, 1, 0, -1, 0, -1, 0, 1]
FRAME_SKIP = 5


def step(model, data, action):
    data.ctrl[:] = action
    mujoco.mj_step(model, data, FRAME_SKIP)


def probe(model, sd, trials, rng):
    d10, d100 = 0.0, 0.0
    for _ in range(trials):
        data = mujoco.MjData(model)
        data.qpos[:] = INIT_QPOS
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        for _ in range(10):
            step(model, data, np.zeros(8))
        x0 = data.qpos[:2].copy()
        for t in range(100):
            step(model, data, np.clip(sd * rng.standard_normal(8), -30, 30))
            if t == 9:
                d10 += np.linalg.norm(data.qpos[:2] - x0) / trials
        d100 += np.linalg.norm(data.qpos[:2] - x0) / trials
    return d10, d100


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=5, help="independent repeats of the 20 trials")
    ap.add_argument("--out", default=None)
    ap.add_argument("--solimp", choices=["plain", "blocks"], default="plain",
                    help="plain: the ant.xml default (0.8, 0.8, 0.01); blocks: (0.995, 0.995, 0.01), which "
                         "maze_env.py sets when the maze has a movable block (Push, Fall, Block, BlockMaze)")
    args = ap.parse_args()
    solimp = "0.8 0.8 0.01" if args.solimp == "plain" else "0.995 0.995 0.01"
    model = mujoco.MjModel.from_xml_string(ANT_XML.replace("SOLIMP", solimp))
    out = {"mujoco": mujoco.__version__, "trials": args.trials, "solimp": solimp, "sd": {}}
    for sd in [0.0, 1.0, 3.0, 10.0]:
        runs = [probe(model, sd, args.trials, np.random.default_rng(s)) for s in range(args.seeds)]
        a = np.array(runs)
        out["sd"][str(sd)] = {
            "after_10": float(a[:, 0].mean()),
            "after_100": float(a[:, 1].mean()),
            "after_10_spread": float(a[:, 0].std()),
            "after_100_spread": float(a[:, 1].std()),
        }
        print(f"mujoco sd {sd:4.1f}: mean |dxy| after 10 steps {a[:, 0].mean():.4f} (± {a[:, 0].std():.4f} "
              f"across {args.seeds} seeds), after 100 steps {a[:, 1].mean():.3f} (± {a[:, 1].std():.3f})")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")


if __name__ == "__main__":
    main()
