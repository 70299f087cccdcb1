//! Point Maze (reference §1.2, §1.3 with S = 4, §2 point_maze row).
//!
//! The point is kinematic: a[0] pushes along the heading, a[1] turns it. The reference then runs
//! one MuJoCo step with the velocities it kept, which move the point by qvel·dt; the floor
//! contact's friction slows vx, vy (`velocity_decay`, 0.82 a step as measured in MuJoCo; 1 keeps
//! them constant, as goalspace's first version did) and leaves vθ.

use crate::maze::{Cell, Maze, MazeLayout};
use crate::view::{self, ChannelOrder, Class, ViewMode};
use goalspace_core::{BoxSpace, Env, EnvSpec, ObsSpec, PluginConfig, Result, SuccessRule, TaskSpec};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of `point_maze`.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PointMazeConfig {
    /// `maze` (⊃, the reference) or `maze_reflected` (∩).
    pub maze: MazeLayout,
    /// Cell size S (reference: 4 for the point).
    pub scale: f32,
    /// Steps per episode (reference: 500).
    pub episode_len: usize,
    /// `final`: distance < threshold at the last step (reference); `any`: at any step.
    pub success_rule: SuccessRule,
    /// An episode succeeds when the distance to the goal is below this (reference: 5).
    pub success_threshold: f32,
    /// Reset noise: qpos U(±reset_pos_noise), qvel reset_vel_noise·N(0,1) (reference §1.1).
    pub reset_pos_noise: f32,
    /// Std of the Gaussian noise on every velocity at reset (reference: 0.1).
    pub reset_vel_noise: f32,
    /// vx, vy are multiplied by this every step: in MuJoCo the floor contact's friction takes
    /// them to ≈ 0 in 20–30 steps, which 0.82 (the default) approximates (DIFFERENCES.md,
    /// measured); 1 keeps the reset velocities for the whole episode, as goalspace did before
    /// (runs saved then resume with 1). vθ stays either way, as in MuJoCo.
    pub velocity_decay: f32,
    /// Wall contact: a step that ends inside a wall's square by at most this much from a free
    /// face is put just outside that face (the point slides along the wall, as MuJoCo's sphere
    /// contact lets it) instead of being undone. 0.1 (the default) matches MuJoCo beside a
    /// wall's end (DIFFERENCES.md, measured); 0 is the manual collision alone, as goalspace had
    /// it before (runs saved then resume with 0).
    pub wall_push_out: f32,
    /// The heading θ in the observation: `unwrapped` (the reference: qpos as MuJoCo keeps it, a
    /// running sum of the turns) or `wrapped` to (−π, π]. The dynamics are the same either way.
    pub heading: Heading,
    /// The Images variant: the 5×5×3 top-down view appended (82-D), x,y masked out of the
    /// networks, goals relative to the point (reference §1.4).
    pub images: bool,
    /// Images variant: `reference` (the reference's truncating view, §1.4) or `exact` (area overlap).
    pub view: ViewMode,
    /// Images variant: `reference` (walls, chasms, blocks) or `paper` (walls, blocks, chasms).
    pub channels: ChannelOrder,
}

impl Default for PointMazeConfig {
    fn default() -> Self {
        Self {
            maze: MazeLayout::Maze,
            scale: 4.0,
            episode_len: 500,
            success_rule: SuccessRule::Final,
            success_threshold: 5.0,
            reset_pos_noise: 0.1,
            reset_vel_noise: 0.1,
            velocity_decay: 0.82,
            wall_push_out: 0.1,
            heading: Heading::Unwrapped,
            images: false,
            view: ViewMode::Reference,
            channels: ChannelOrder::Reference,
        }
    }
}

impl PluginConfig for PointMazeConfig {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        if !matches!(self.maze, MazeLayout::Maze | MazeLayout::MazeReflected) {
            p.push(("maze".into(), "the point env supports `maze` and `maze_reflected`".into()));
        }
        if self.scale.is_nan() || self.scale <= 0.0 {
            p.push(("scale".into(), format!("must be > 0, got {}", self.scale)));
        }
        if self.episode_len == 0 {
            p.push(("episode_len".into(), "must be ≥ 1".into()));
        }
        if self.success_threshold.is_nan() || self.success_threshold <= 0.0 {
            p.push(("success_threshold".into(), "must be > 0".into()));
        }
        if !(0.0..=1.0).contains(&self.velocity_decay) {
            p.push(("velocity_decay".into(), format!("must lie in [0, 1], got {}", self.velocity_decay)));
        }
        if !(0.0..=self.scale / 2.0).contains(&self.wall_push_out) {
            p.push((
                "wall_push_out".into(),
                format!("must lie in [0, scale / 2 = {}], got {}", self.scale / 2.0, self.wall_push_out),
            ));
        }
        if self.reset_pos_noise < 0.0 || self.reset_vel_noise < 0.0 {
            p.push(("reset_pos_noise".into(), "noise must be ≥ 0".into()));
        }
        p
    }

    /// Runs saved before `velocity_decay` existed kept vx, vy constant; before `wall_push_out`,
    /// a step into a wall was undone whole.
    fn saved_defaults() -> Vec<(&'static str, serde_json::Value)> {
        vec![("velocity_decay", serde_json::json!(1.0)), ("wall_push_out", serde_json::json!(0.0))]
    }
}

/// How the observation gives the heading.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Heading {
    /// θ as MuJoCo's hinge keeps it, unbounded (reference §1.2).
    #[default]
    Unwrapped,
    /// θ wrapped to (−π, π].
    Wrapped,
}

/// θ in (−π, π].
fn wrap_angle(t: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let w = t - TAU * ((t + PI) / TAU).floor();
    // floor puts −π in [−π, π); move it to +π.
    if w <= -PI { w + TAU } else { w }
}

/// Physics timestep of the point model (reference §1.2).
pub const DT: f32 = 0.02;
/// The push action is scaled by 0.2 before use (reference §1.2).
pub const PUSH_SCALE: f32 = 0.2;

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
struct State {
    qpos: [f32; 3],
    qvel: [f32; 3],
    t: u32,
}

pub struct PointMaze {
    spec: EnvSpec,
    pub maze: Maze,
    cfg: PointMazeConfig,
    state: State,
}

impl PointMaze {
    pub fn new(cfg: PointMazeConfig) -> Result<Self> {
        let maze = Maze::new(cfg.maze, cfg.scale, 0.5);
        // Reference §6: eval goals (8,0), (8,8), (0,8), training goals U[−2,10]² for S = 4; both
        // scale with S, and the reflected maze transposes them.
        let k = cfg.scale / 4.0;
        let mut eval: Vec<Vec<f32>> = vec![vec![8.0 * k, 0.0], vec![8.0 * k, 8.0 * k], vec![0.0, 8.0 * k]];
        if cfg.maze == MazeLayout::MazeReflected {
            eval.iter_mut().for_each(|g| g.swap(0, 1));
        }
        let mut names = ["x", "y", "theta", "vx", "vy", "vtheta"].map(String::from).to_vec();
        let mut half_range = vec![10.0 * k, 10.0 * k, 0.5, 1.0, 1.0, 1.0];
        if cfg.images {
            for i in 0..view::LEN {
                names.push(format!("view_{}_{}_{}", i / 15, (i / 3) % 5, i % 3));
                half_range.push(1.0);
            }
        }
        names.push("time".into());
        half_range.push(1.0);
        let dim = names.len();
        let mut mask = vec![1.0; dim];
        if cfg.images {
            mask[0] = 0.0;
            mask[1] = 0.0;
        }
        let spec = EnvSpec {
            name: "point_maze".into(),
            obs: ObsSpec {
                dim,
                names,
                xy: [0, 1],
                time_index: Some(dim - 1),
                mask,
                half_range,
                position_dims: vec![0, 1, 2],
                position_half_range: vec![10.0 * k, 10.0 * k, 0.5],
            },
            action: BoxSpace::new(vec![-1.0, -0.25], vec![1.0, 0.25]),
            episode_len: cfg.episode_len,
            task: TaskSpec {
                goal_indices: vec![0, 1],
                train_goals: BoxSpace::new(vec![-2.0 * k; 2], vec![10.0 * k; 2]),
                eval_goals: eval,
                // (0,8), behind the inner wall; (8,0) in the ∩ maze: the corridor's far end.
                headline_goal: 2,
                success_rule: cfg.success_rule,
                success_threshold: cfg.success_threshold,
                relative_goal: cfg.images,
            },
            map: Some(maze.grid_map()),
            images: cfg.images,
        };
        Ok(Self { spec, maze, cfg, state: State::default() })
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[..3].copy_from_slice(&self.state.qpos);
        if self.cfg.heading == Heading::Wrapped {
            obs[2] = wrap_angle(obs[2]);
        }
        obs[3..6].copy_from_slice(&self.state.qvel);
        let mut i = 6;
        if self.cfg.images {
            let v = &mut obs[6..6 + view::LEN];
            v.fill(0.0);
            let a = [self.state.qpos[0], self.state.qpos[1]];
            let ch = self.cfg.channels.channel(Class::Wall);
            for (r, c) in self.maze.cells(|c| c == Cell::Wall) {
                let (x, y) = self.maze.cell_center(r, c);
                view::add_object(v, self.cfg.view, self.cfg.scale, a, [x, y], ch);
            }
            i += view::LEN;
        }
        obs[i] = self.state.t as f32 * 0.001;
    }

    /// Place the point (tests and rendering).
    pub fn set_pose(&mut self, x: f32, y: f32, theta: f32) {
        self.state.qpos = [x, y, theta];
        self.state.qvel = [0.0; 3];
    }
}

impl Env for PointMaze {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng, obs: &mut [f32]) {
        let (pn, vn) = (self.cfg.reset_pos_noise, self.cfg.reset_vel_noise);
        for q in &mut self.state.qpos {
            *q = if pn > 0.0 { rng.gen_range(-pn..pn) } else { 0.0 };
        }
        for v in &mut self.state.qvel {
            *v = vn * goalspace_core::normal(rng);
        }
        self.state.t = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) {
        let a0 = action[0].clamp(-1.0, 1.0) * PUSH_SCALE;
        let a1 = action[1].clamp(-0.25, 0.25);
        let [x0, y0, theta] = self.state.qpos;
        // Kinematic step with the *updated* heading (reference §1.2).
        let th = theta + a1;
        let mut x = (x0 + th.cos() * a0).clamp(-100.0, 100.0);
        let mut y = (y0 + th.sin() * a0).clamp(-100.0, 100.0);
        // The physics step: velocities over dt, vx and vy first slowed by the floor's friction
        // (`velocity_decay`; × 1.0 is exact, so the default keeps them bit for bit).
        self.state.qvel[0] *= self.cfg.velocity_decay;
        self.state.qvel[1] *= self.cfg.velocity_decay;
        let [vx, vy, vt] = self.state.qvel;
        x += vx * DT;
        y += vy * DT;
        let th = th + vt * DT;
        // Manual collision: a step that ends inside a wall square keeps the old x, y — unless it
        // is only `wall_push_out` deep, when it is put back out along the face (the contact).
        if self.maze.in_wall(x, y) {
            let out = self.cfg.wall_push_out;
            let pushed = if out > 0.0 { self.maze.push_out(x, y, out) } else { None };
            (x, y) = pushed.unwrap_or((x0, y0));
        }
        self.state.qpos = [x, y, th];
        self.state.t += 1;
        self.write_obs(obs);
    }

    fn save_state(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.state)
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<()> {
        self.state = goalspace_core::from_bytes(bytes, "point_maze state")?;
        Ok(())
    }

    fn scene(&self) -> Option<goalspace_core::Scene> {
        let hs = self.cfg.scale / 2.0;
        let walls = self
            .maze
            .cells(|c| c == Cell::Wall)
            .into_iter()
            .map(|(i, j)| {
                let (x, y) = self.maze.cell_center(i, j);
                goalspace_core::Rect::centred(x, y, hs, hs)
            })
            .collect();
        Some(goalspace_core::Scene {
            walls,
            agent: [self.state.qpos[0], self.state.qpos[1]],
            ..Default::default()
        })
    }
}

impl PointMaze {
    pub fn state_xy(&self) -> (f32, f32) {
        (self.state.qpos[0], self.state.qpos[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn env() -> PointMaze {
        PointMaze::new(PointMazeConfig::default()).unwrap()
    }

    /// With velocity_decay = 0.82 (the default) vx, vy fall as MuJoCo's did (12 % of the reset
    /// value after 10 steps, 0.4 % after 30: experiments/evidence/point_mujoco); with 1 they stay;
    /// vθ stays either way.
    #[test]
    fn velocity_decay_slows_vx_vy_as_mujoco_did_and_keeps_vtheta() {
        for (k, after10, after30) in
            [(1.0f32, (0.999, 1.001), (0.999, 1.001)), (0.82, (0.08, 0.2), (0.0, 0.01))]
        {
            let mut e = PointMaze::new(PointMazeConfig { velocity_decay: k, ..Default::default() }).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let mut o = [0.0f32; 7];
            e.reset(&mut rng, &mut o);
            let v0 = [o[3], o[4], o[5]];
            for t in 1..=30 {
                e.step(&[0.0, 0.0], &mut o);
                let r: Vec<f32> = (0..3).map(|i| o[3 + i] / v0[i]).collect();
                let want = match t {
                    10 => after10,
                    30 => after30,
                    _ => continue,
                };
                assert!(r[0] >= want.0 as f32 && r[0] <= want.1 as f32, "k {k}, step {t}: {r:?}");
                assert!((r[0] - r[1]).abs() < 1e-5 && r[2] == 1.0, "k {k}, step {t}: {r:?}");
            }
        }
        assert_eq!(PointMazeConfig::default().velocity_decay, 0.82);
        let bad = PointMazeConfig { velocity_decay: 1.5, ..Default::default() };
        assert!(bad.validate().iter().any(|(k, _)| k == "velocity_decay"));
    }

    /// Turning one way for 100 steps: the unwrapped heading is the running sum of the turns (25
    /// rad), the wrapped one the same angle in (−π, π]; x, y are the same either way.
    #[test]
    fn wrapped_heading_is_the_same_angle_in_minus_pi_to_pi() {
        let run = |heading| {
            let mut e = PointMaze::new(PointMazeConfig { heading, ..Default::default() }).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let mut o = [0.0f32; 7];
            e.reset(&mut rng, &mut o);
            let mut seen = Vec::new();
            for _ in 0..100 {
                e.step(&[0.3, 0.25], &mut o);
                seen.push(o);
            }
            seen
        };
        let (u, w) = (run(Heading::Unwrapped), run(Heading::Wrapped));
        assert!(u[99][2] > 24.0, "{}", u[99][2]);
        for (a, b) in u.iter().zip(&w) {
            assert!(b[2] > -std::f32::consts::PI && b[2] <= std::f32::consts::PI, "{}", b[2]);
            let d = (a[2] - b[2]) / std::f32::consts::TAU;
            assert!((d - d.round()).abs() < 1e-4, "{} vs {}", a[2], b[2]);
            assert_eq!((a[0], a[1], a[3], a[4]), (b[0], b[1], b[3], b[4]));
        }
        assert_eq!(wrap_angle(-std::f32::consts::PI), std::f32::consts::PI);
        assert_eq!(wrap_angle(0.5), 0.5);
    }

    #[test]
    fn observation_layout_and_time_feature() {
        let mut e = env();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut o = [0.0; 7];
        e.reset(&mut rng, &mut o);
        assert!(o[0].abs() <= 0.1 && o[1].abs() <= 0.1 && o[2].abs() <= 0.1);
        assert_eq!(o[6], 0.0);
        e.step(&[0.0, 0.0], &mut o);
        assert!((o[6] - 0.001).abs() < 1e-7);
    }

    #[test]
    fn images_variant_appends_the_view_and_masks_xy() {
        let mut e = PointMaze::new(PointMazeConfig { images: true, ..Default::default() }).unwrap();
        assert_eq!(e.spec().obs_dim(), 82);
        assert_eq!(e.spec().obs.mask[..3], [0.0, 0.0, 1.0]);
        assert!(e.spec().task.relative_goal);
        e.set_pose(0.0, 0.0, 0.0);
        let mut o = [0.0; 82];
        e.step(&[0.0, 0.0], &mut o);
        // From the start cell (grid (1,1)) the wall below (grid (0,1)) is pixel (1, 2), the one to
        // the left (grid (1,0)) pixel (2, 1); the cell to the right (grid (1,2)) is free.
        let px = |r: usize, c: usize| o[6 + (r * 5 + c) * 3];
        assert!((px(1, 2) - 1.0).abs() < 0.05 && (px(2, 1) - 1.0).abs() < 0.05);
        assert!(px(2, 3) < 0.05 && px(2, 2) < 0.05);
        assert!((o[81] - 0.001).abs() < 1e-7);
    }

    #[test]
    fn kinematic_step_uses_updated_heading() {
        let mut e = env();
        e.set_pose(0.0, 0.0, 0.0);
        let mut o = [0.0; 7];
        e.step(&[1.0, 0.25], &mut o);
        assert!((o[0] - 0.2 * 0.25f32.cos()).abs() < 1e-6);
        assert!((o[1] - 0.2 * 0.25f32.sin()).abs() < 1e-6);
        assert!((o[2] - 0.25).abs() < 1e-6);
        // Actions are clipped to the bounds.
        e.set_pose(0.0, 0.0, 0.0);
        e.step(&[5.0, 0.0], &mut o);
        assert!((o[0] - 0.2).abs() < 1e-6);
    }

    #[test]
    fn point_cannot_pass_through_a_wall() {
        // The wall cell right of the corridor's end (8, 0) is centred at (12, 0): its face is x = 10.
        let mut e = env();
        e.set_pose(8.0, 0.0, 0.0);
        let mut o = [0.0; 7];
        for _ in 0..200 {
            e.step(&[1.0, 0.0], &mut o);
            assert!(o[0] < 10.0, "crossed the wall face: x = {}", o[0]);
        }
        assert!(o[0] > 9.7, "the point should reach the wall, x = {}", o[0]);
        // The wall below the start row: y = −2 is the face of the cell centred at (0, −4).
        e.set_pose(0.0, 0.0, -std::f32::consts::FRAC_PI_2);
        for _ in 0..200 {
            e.step(&[1.0, 0.0], &mut o);
            assert!(o[1] > -2.0);
        }
        // The inner wall between the two corridors (cells (2,1),(2,2): centres (0,4),(4,4)).
        e.set_pose(2.0, 0.0, std::f32::consts::FRAC_PI_2);
        for _ in 0..200 {
            e.step(&[1.0, 0.0], &mut o);
            assert!(o[1] < 2.0);
        }
    }

    /// The manual collision alone (`wall_push_out = 0`, goalspace's point before 2026-12-21)
    /// undoes a step that ends in a wall whole (no sliding, reference §1.2):
    /// beside the inner wall's end, a point heading for a target over the wall's corner does not
    /// move at all, and one heading up first goes round. This is where the campaign's Point Maze
    /// policies stop short of (0,8) (`goalspace trace`: `line_blocked` and still).
    #[test]
    fn a_step_into_a_wall_is_undone_whole_so_the_point_sticks_beside_it() {
        let mut e = PointMaze::new(PointMazeConfig { wall_push_out: 0.0, ..Default::default() }).unwrap();
        let map = e.spec().map.clone().unwrap();
        let (at, target) = ((6.05, 5.4), (5.5, 6.3));
        assert!(!map.is_wall(at.0, at.1) && !map.is_wall(target.0, target.1));
        assert!(map.line_blocked(at, target), "the straight line cuts the corner at (6, 6)");
        assert!(!map.line_blocked(at, (6.5, 7.0)) && !map.line_blocked((8.0, 0.0), (8.0, 8.0)));
        assert!(map.line_blocked((0.0, 0.0), (0.0, 8.0)), "the inner wall lies between");
        assert!(map.line_blocked((8.0, 0.0), (30.0, 0.0)), "outside the maze");
        assert!((map.wall_distance(at.0, at.1) - 0.05).abs() < 1e-5, "the inner wall's end face x = 6");
        assert_eq!((map.wall_distance(8.0, 0.0), map.wall_distance(0.0, 1.5)), (2.0, 0.5));
        assert_eq!((map.wall_distance(5.0, 5.0), map.wall_distance(40.0, 0.0)), (0.0, 0.0));
        let heading = (target.1 - at.1).atan2(target.0 - at.0);
        e.set_pose(at.0, at.1, heading);
        let mut o = [0.0; 7];
        for _ in 0..50 {
            e.step(&[1.0, 0.0], &mut o);
            assert_eq!((o[0], o[1]), at, "a step into the wall moved the point");
        }
        e.set_pose(at.0, at.1, std::f32::consts::FRAC_PI_2);
        for _ in 0..5 {
            e.step(&[1.0, 0.0], &mut o);
        }
        assert!(o[1] > 6.0 && !map.line_blocked((o[0], o[1]), target), "({}, {})", o[0], o[1]);
    }

    /// With `wall_push_out` a step a little into a wall slides along it, as MuJoCo's point does
    /// beside the inner wall's end at a shallow heading (104°: over the corner in 20 steps; the
    /// manual collision alone stops it at the face); a steep one (161°) is still undone, as in
    /// MuJoCo; and no step ever ends inside a wall.
    #[test]
    fn wall_push_out_slides_along_a_face_and_never_ends_in_a_wall() {
        let run = |out: f32, deg: f32| {
            let mut e = PointMaze::new(PointMazeConfig { wall_push_out: out, ..Default::default() }).unwrap();
            e.set_pose(6.05, 5.4, deg.to_radians());
            let mut o = [0.0; 7];
            for _ in 0..20 {
                e.step(&[1.0, 0.0], &mut o);
                assert!(!e.maze.in_wall(o[0], o[1]), "inside a wall at ({}, {})", o[0], o[1]);
            }
            (o[0], o[1])
        };
        let (x, y) = run(0.05, 104.0);
        assert!(y > 6.5 && x < 6.0, "slid over the corner: ({x}, {y})");
        let (x, y) = run(0.0, 104.0);
        assert!(y < 6.0 && x >= 6.0, "the manual collision alone stops at the face: ({x}, {y})");
        assert_eq!(run(0.05, 161.0), (6.05, 5.4), "a steep step is undone");
        // Along the bar's top face from above, a push into it slides (x moves, y stays on the face).
        let mut e = PointMaze::new(PointMazeConfig { wall_push_out: 0.05, ..Default::default() }).unwrap();
        e.set_pose(2.0, 6.01, -(10f32.to_radians()));
        let mut o = [0.0; 7];
        for _ in 0..10 {
            e.step(&[1.0, 0.0], &mut o);
        }
        assert!(o[0] > 3.5 && (o[1] - 6.0).abs() < 0.02, "({}, {})", o[0], o[1]);
        // experiments/evidence/point_mujoco/point_walls.py's 441 starts beside the inner wall's end
        // (its mirror of this rule gives 104, 68, 30 still; MuJoCo 50): the same counts here.
        let still = |out: f32| {
            let mut n = 0;
            for a in 0..7 {
                for b in 0..7 {
                    for c in 0..9 {
                        let (x0, y0) = (6.02 + 0.08 * a as f32, 4.6 + 1.3 / 6.0 * b as f32);
                        let deg = 95.0 + 75.0 / 8.0 * c as f32;
                        let mut e =
                            PointMaze::new(PointMazeConfig { wall_push_out: out, ..Default::default() })
                                .unwrap();
                        e.set_pose(x0, y0, deg.to_radians());
                        let mut o = [0.0; 7];
                        for _ in 0..20 {
                            e.step(&[1.0, 0.0], &mut o);
                        }
                        n += usize::from((o[0] - x0).hypot(o[1] - y0) < 0.1);
                    }
                }
            }
            n
        };
        assert_eq!((still(0.0), still(0.05), still(0.1)), (104, 68, 30));
        assert_eq!(PointMazeConfig::default().wall_push_out, 0.1);
        let bad = PointMazeConfig { wall_push_out: 2.5, ..Default::default() };
        assert!(bad.validate().iter().any(|(k, _)| k == "wall_push_out"));
    }

    #[test]
    fn corridor_leads_around_to_the_far_goal() {
        // Drive the ⊃ corridor by hand: right, up, left. Reaching (0, 8) proves the free cells connect.
        let mut e = env();
        e.set_pose(0.0, 0.0, 0.0);
        let mut o = [0.0; 7];
        let drive = |e: &mut PointMaze, heading: f32, n: usize, o: &mut [f32; 7]| {
            let (x, y, _) = (o[0], o[1], 0);
            e.set_pose(x, y, heading);
            for _ in 0..n {
                e.step(&[1.0, 0.0], o);
            }
        };
        drive(&mut e, 0.0, 40, &mut o);
        drive(&mut e, std::f32::consts::FRAC_PI_2, 40, &mut o);
        drive(&mut e, std::f32::consts::PI, 40, &mut o);
        assert!(o[0] < 1.0 && (o[1] - 8.0).abs() < 2.0, "ended at ({}, {})", o[0], o[1]);
    }

    #[test]
    fn same_seed_same_episode_and_state_round_trip() {
        let run = |seed, save_at: Option<usize>| {
            let mut e = env();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut o = [0.0; 7];
            e.reset(&mut rng, &mut o);
            let mut saved = None;
            let mut after = Vec::new();
            for i in 0..50 {
                if Some(i) == save_at {
                    saved = Some(e.save_state());
                }
                e.step(&[(i as f32 * 0.3).sin(), 0.1], &mut o);
                if save_at.is_some_and(|k| i >= k) {
                    after.push(o);
                }
            }
            (o, e.save_state(), saved, after)
        };
        let (a, s, _, _) = run(7, None);
        let (b, s2, _, _) = run(7, None);
        assert_eq!(a, b);
        assert_eq!(s, s2, "the same seed gives the same whole state");
        // Another seed starts elsewhere (reset noise) and so ends elsewhere.
        let (c, s3, _, _) = run(8, None);
        assert_ne!(a, c);
        assert_ne!(s, s3);
        // Saved mid-episode and loaded into a fresh env, the state (positions, velocities and
        // the step counter) continues exactly as the uninterrupted episode.
        let (_, end, saved, after) = run(7, Some(20));
        let mut e = env();
        e.load_state(&saved.unwrap()).unwrap();
        let mut o = [0.0; 7];
        for (j, i) in (20..50).enumerate() {
            e.step(&[(i as f32 * 0.3).sin(), 0.1], &mut o);
            assert_eq!(o, after[j], "step {i} after the round trip");
        }
        assert_eq!(e.save_state(), end, "the whole state matches at the end");
        assert!((o[6] - 0.050).abs() < 1e-6, "time feature: {}", o[6]);
    }
}
