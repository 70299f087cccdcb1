"""The reference's point in the ⊃ maze, stepped in MuJoCo: what the walls do to it.

point.xml is §1.2's model; the walls are §1.3's (cell size S = 4, boxes of half-extent (2, 2, 1) at
z = 1, contype = conaffinity = 1, so the point's sphere, contype 1, collides with them). Each step
is the reference's: heading += a1, x,y += 0.2·a0 along the new heading, qpos written back with the
old qvel, one physics step, then the manual collision (§1.2: a new x,y inside the closed square of
a wall cell puts x,y back). goalspace's point had the manual collision only before `wall_push_out`.

Prints four things:
- a point heading straight for a wall face: where its centre stops;
- a point beside the inner wall's end (x = 6 is its face) heading for a target over the wall's
  corner, (5.5, 6.3), with constant full push: where it is after 10, 20, 50 steps;
- under uniform random actions from the start, the closest its centre comes to any wall;
- 441 starts beside the inner wall's end (x 6.02–6.5, y 4.6–5.9, headings 95°–170°), 20 steps of
  full push each: how many stay put (moved < 0.1) in MuJoCo and in goalspace's point with
  `wall_push_out` 0 (the manual collision alone), 0.05 and 0.1 (the same rule as
  plugins/envs/src/maze.rs `push_out`), and how often each agrees with MuJoCo on which stay put;
- where the campaign's Point Maze policies stop short of (0,8) (x 6.0–6.1, y 5.1–5.4, `goalspace
  trace`), headings 110°, 120°, 130°: how many of the 12 get over the corner (x < 6, y > 6) in 20
  steps, in MuJoCo and in goalspace with each `wall_push_out`.
Usage: python3 point_walls.py
"""
import mujoco
import numpy as np

S = 4.0
# §1.3's ⊃ maze, rows along +y, the robot's cell (1, 1) at the origin.
GRID = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]
WALLS = [((j - 1) * S, (i - 1) * S) for i, row in enumerate(GRID) for j, b in enumerate(row) if b]

point = open(__file__.replace("point_walls.py", "point.xml")).read()
boxes = "".join(
    f'<geom type="box" pos="{x} {y} 1" size="2 2 1" contype="1" conaffinity="1" rgba="0.4 0.4 0.4 1"/>'
    for x, y in WALLS
)
m = mujoco.MjModel.from_xml_string(point.replace("<worldbody>", "<worldbody>" + boxes))
d = mujoco.MjData(m)


def in_wall(x, y):
    return any(abs(x - cx) <= S / 2 and abs(y - cy) <= S / 2 for cx, cy in WALLS)


def wall_distance(x, y):
    return min(np.hypot(max(abs(x - cx) - 2, 0), max(abs(y - cy) - 2, 0)) for cx, cy in WALLS)


def push_out(x, y, depth):
    """goalspace's `Maze::push_out`: just outside the nearest free face within `depth`, or None."""
    free = lambda i, j: 0 <= i < 5 and 0 <= j < 5 and not GRID[i][j]
    for i, row in enumerate(GRID):
        for j, b in enumerate(row):
            cx, cy = (j - 1) * S, (i - 1) * S
            if not b or abs(x - cx) > S / 2 or abs(y - cy) > S / 2:
                continue
            faces = [(free(i, j + 1), cx + 2 - x, (cx + 2 + 1e-6, y)), (free(i, j - 1), x - (cx - 2), (cx - 2 - 1e-6, y)),
                     (free(i + 1, j), cy + 2 - y, (x, cy + 2 + 1e-6)), (free(i - 1, j), y - (cy - 2), (x, cy - 2 - 1e-6))]
            ok = [f for f in faces if f[0] and f[1] <= depth]
            if not ok:
                return None
            x, y = min(ok, key=lambda f: f[1])[2]
    return None if in_wall(x, y) else (x, y)


def goalspace_point(x, y, th, n, depth):
    """goalspace's step at constant full push and no turn: kinematic move, then the collision."""
    for _ in range(n):
        nx, ny = x + np.cos(th) * 0.2, y + np.sin(th) * 0.2
        if in_wall(nx, ny):
            p = push_out(nx, ny, depth) if depth > 0 else None
            if p is None:
                continue
            nx, ny = p
        x, y = nx, ny
    return x, y


def reset(x, y, theta):
    mujoco.mj_resetData(m, d)
    d.qpos[:] = (x, y, theta)
    mujoco.mj_forward(m, d)


def step(a0, a1, manual=True):
    old = d.qpos[:2].copy()
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    qpos[2] += a1
    qpos[0] = np.clip(qpos[0] + np.cos(qpos[2]) * 0.2 * a0, -100, 100)
    qpos[1] = np.clip(qpos[1] + np.sin(qpos[2]) * 0.2 * a0, -100, 100)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    mujoco.mj_step(m, d)
    if manual and in_wall(d.qpos[0], d.qpos[1]):
        d.qpos[:2] = old
        mujoco.mj_forward(m, d)


print(f"mujoco {mujoco.__version__}")
reset(8.0, 0.0, 0.0)
for _ in range(100):
    step(1.0, 0.0)
print(f"heading +x from (8, 0) toward the wall face x = 10, 100 steps: x = {d.qpos[0]:.3f}")

for start in [(6.5, 5.4), (6.05, 5.4)]:
    target = (5.5, 6.3)
    reset(*start, np.arctan2(target[1] - start[1], target[0] - start[0]))
    seen = []
    for t in range(1, 51):
        step(1.0, 0.0)
        if t in (1, 10, 20, 50):
            seen.append(f"t={t}: ({d.qpos[0]:.2f}, {d.qpos[1]:.2f})")
    print(f"from {start} heading for {target}, full push: " + ", ".join(seen))

rng = np.random.default_rng(0)
closest = []
for ep in range(20):
    reset(*rng.uniform(-0.1, 0.1, 3))
    c = np.inf
    for t in range(500):
        step(*rng.uniform([-1, -0.25], [1, 0.25]))
        c = min(c, wall_distance(d.qpos[0], d.qpos[1]))
    closest.append(c)
print(f"random actions, 20 episodes of 500 steps: the centre's closest approach to a wall, "
      f"median {np.median(closest):.3f}, min {np.min(closest):.3f}")

starts = [(x0, y0, g) for x0 in np.linspace(6.02, 6.5, 7) for y0 in np.linspace(4.6, 5.9, 7)
          for g in np.linspace(95, 170, 9)]
ends = []
for x0, y0, g in starts:
    reset(x0, y0, np.deg2rad(g))
    for _ in range(20):
        step(1.0, 0.0)
    ends.append((d.qpos[0], d.qpos[1]))
still = lambda e: np.array([np.hypot(a - s[0], b - s[1]) < 0.1 for (a, b), s in zip(e, starts)])
mj = still(ends)
print(f"{len(starts)} starts beside the inner wall's end, 20 steps of full push: MuJoCo stays put in {mj.sum()}")
for depth in [0.0, 0.05, 0.1]:
    ours = still([goalspace_point(x, y, np.deg2rad(g), 20, depth) for x, y, g in starts])
    print(f"  goalspace wall_push_out = {depth}: stays put in {ours.sum()}, agrees with MuJoCo on {np.mean(ours == mj):.2f} of starts")

stops = [(6.0, 5.4), (6.05, 5.3), (6.1, 5.2), (6.02, 5.1)]
over = lambda x, y: x < 6.0 and y > 6.0
n = {"MuJoCo": 0, 0.0: 0, 0.05: 0, 0.1: 0}
for x0, y0 in stops:
    for g in (110, 120, 130):
        reset(x0 + 1e-3, y0, np.deg2rad(g))
        for _ in range(20):
            step(1.0, 0.0)
        n["MuJoCo"] += over(d.qpos[0], d.qpos[1])
        for depth in (0.0, 0.05, 0.1):
            n[depth] += over(*goalspace_point(x0 + 1e-3, y0, np.deg2rad(g), 20, depth))
print("where the campaign's policies stop (12 starts): over the corner in 20 steps: "
      + ", ".join(f"{k if k == 'MuJoCo' else 'wall_push_out = ' + str(k)} {v}" for k, v in n.items()))
