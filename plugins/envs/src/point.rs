//! Point Maze (reference §1.2, §1.3 with S = 4, §2 point_maze row).
//!
//! The point is kinematic: a[0] pushes along the heading, a[1] turns it. The reference then runs
//! one MuJoCo step with the velocities it kept; nothing acts on them (slide joints, no actuator,
//! no z dof so no normal load, hence no friction), so they stay at their reset values and move
//! the point by qvel·dt. We integrate that exactly (constant velocity over dt = 0.02).

use crate::maze::{Maze, MazeLayout};
use goalspace_core::{BoxSpace, Env, EnvSpec, ObsSpec, PluginConfig, Result, SuccessRule, TaskSpec};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of `point_maze`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PointMazeConfig {
    /// `maze` (⊃, the reference) or `maze_reflected` (∩).
    pub maze: MazeLayout,
    /// Cell size S (reference: 4 for the point).
    pub scale: f32,
    pub episode_len: usize,
    /// `final`: distance < threshold at the last step (reference); `any`: at any step.
    pub success_rule: SuccessRule,
    pub success_threshold: f32,
    /// Reset noise: qpos U(±reset_pos_noise), qvel reset_vel_noise·N(0,1) (reference §1.1).
    pub reset_pos_noise: f32,
    pub reset_vel_noise: f32,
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
        if self.reset_pos_noise < 0.0 || self.reset_vel_noise < 0.0 {
            p.push(("reset_pos_noise".into(), "noise must be ≥ 0".into()));
        }
        p
    }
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
        let names = ["x", "y", "theta", "vx", "vy", "vtheta", "time"].map(String::from).to_vec();
        let spec = EnvSpec {
            name: "point_maze".into(),
            obs: ObsSpec {
                dim: 7,
                names,
                xy: [0, 1],
                time_index: Some(6),
                mask: vec![1.0; 7],
                half_range: vec![10.0 * k, 10.0 * k, 0.5, 1.0, 1.0, 1.0, 1.0],
                position_dims: vec![0, 1, 2],
                position_half_range: vec![10.0 * k, 10.0 * k, 0.5],
            },
            action: BoxSpace::new(vec![-1.0, -0.25], vec![1.0, 0.25]),
            episode_len: cfg.episode_len,
            task: TaskSpec {
                goal_indices: vec![0, 1],
                train_goals: BoxSpace::new(vec![-2.0 * k; 2], vec![10.0 * k; 2]),
                eval_goals: eval,
                success_rule: cfg.success_rule,
                success_threshold: cfg.success_threshold,
            },
            map: Some(maze.grid_map()),
        };
        Ok(Self { spec, maze, cfg, state: State::default() })
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[..3].copy_from_slice(&self.state.qpos);
        obs[3..6].copy_from_slice(&self.state.qvel);
        obs[6] = self.state.t as f32 * 0.001;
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
        // The physics step: constant velocities over dt.
        let [vx, vy, vt] = self.state.qvel;
        x += vx * DT;
        y += vy * DT;
        let th = th + vt * DT;
        // Manual collision: a step that ends inside a wall square keeps the old x, y.
        if self.maze.in_wall(x, y) {
            x = x0;
            y = y0;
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
        let run = |seed| {
            let mut e = env();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut o = [0.0; 7];
            e.reset(&mut rng, &mut o);
            for i in 0..50 {
                e.step(&[(i as f32 * 0.3).sin(), 0.1], &mut o);
            }
            (o, e.save_state())
        };
        let (a, s) = run(7);
        let (b, _) = run(7);
        assert_eq!(a, b);
        let mut e = env();
        e.load_state(&s).unwrap();
        let mut o = [0.0; 7];
        e.step(&[0.0, 0.0], &mut o);
        assert!((o[6] - 0.051).abs() < 1e-6);
    }
}
