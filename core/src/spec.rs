//! Spaces and specs: observation layout, action bounds, goal dims, the task.

use serde::{Deserialize, Serialize};

/// An axis-aligned box `[low, high]` per dimension.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    pub low: Vec<f32>,
    pub high: Vec<f32>,
}

impl BoxSpace {
    pub fn new(low: Vec<f32>, high: Vec<f32>) -> Self {
        assert_eq!(low.len(), high.len());
        assert!(low.iter().zip(&high).all(|(l, h)| l <= h), "box low > high");
        Self { low, high }
    }
    /// `[-h, h]` in every one of `dim` dims.
    pub fn symmetric(dim: usize, h: f32) -> Self {
        Self::new(vec![-h; dim], vec![h; dim])
    }
    pub fn from_half_ranges(half: &[f32]) -> Self {
        Self::new(half.iter().map(|h| -h).collect(), half.to_vec())
    }
    pub fn dim(&self) -> usize {
        self.low.len()
    }
    pub fn half_range(&self, i: usize) -> f32 {
        0.5 * (self.high[i] - self.low[i])
    }
    pub fn mid(&self, i: usize) -> f32 {
        0.5 * (self.high[i] + self.low[i])
    }
    pub fn clip(&self, x: &mut [f32]) {
        for (i, v) in x.iter_mut().enumerate() {
            *v = v.clamp(self.low[i], self.high[i]);
        }
    }
    /// A point drawn uniformly from the box into `out` (a dim with low = high is that value): how
    /// training goals are drawn (reference §2, `context_range`).
    pub fn sample(&self, rng: &mut rand_chacha::ChaCha8Rng, out: &mut [f32]) {
        use rand::Rng as _;
        for (i, v) in out.iter_mut().enumerate() {
            *v = if self.low[i] < self.high[i] {
                rng.gen_range(self.low[i]..self.high[i])
            } else {
                self.low[i]
            };
        }
    }
    pub fn contains(&self, x: &[f32]) -> bool {
        x.iter().enumerate().all(|(i, v)| *v >= self.low[i] && *v <= self.high[i])
    }
}

/// Layout of the observation vector.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ObsSpec {
    pub dim: usize,
    /// One name per dim (`x`, `y`, `theta`, `vx`, …, `time`).
    pub names: Vec<String>,
    /// Indices of the agent's x and y.
    pub xy: [usize; 2],
    /// Index of the time feature t·0.001 (reference §1.3), zeroed for representation nets.
    pub time_index: Option<usize>,
    /// Per-dim multiplier applied inside the policy and representation nets (reference §1.4:
    /// x,y are multiplied by 0 when images are on). 1 = visible.
    pub mask: Vec<f32>,
    /// A typical half-range per dim: the goal bounds of the `whole_obs` representation.
    pub half_range: Vec<f32>,
    /// HIRO's original goal space (reference §2, hiro_orig): observation indices and per-dim
    /// half-ranges of the position subset.
    pub position_dims: Vec<usize>,
    pub position_half_range: Vec<f32>,
}

impl ObsSpec {
    /// What a representation network may read: the env's mask with the time feature zeroed too
    /// (reference §1.3–1.4).
    pub fn representation_mask(&self) -> Vec<f32> {
        let mut m = self.mask.clone();
        if let Some(t) = self.time_index {
            m[t] = 0.0;
        }
        m
    }
    pub fn check(&self) {
        assert_eq!(self.names.len(), self.dim);
        assert_eq!(self.mask.len(), self.dim);
        assert_eq!(self.half_range.len(), self.dim);
        assert_eq!(self.position_dims.len(), self.position_half_range.len());
    }
}

/// When an episode counts as a success (spine issue, item 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SuccessRule {
    /// Reference: distance < threshold at the last step (`utils/eval_utils.py`).
    Final,
    /// Any step of the episode (as HRAC counts it).
    Any,
}

/// The task: which observation dims the goal names, where goals come from, and success.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TaskSpec {
    /// Observation indices compared with the task goal G (reference §2 table).
    pub goal_indices: Vec<usize>,
    /// Training goals are drawn uniformly from this box.
    pub train_goals: BoxSpace,
    /// Evaluation goals (reference §6).
    pub eval_goals: Vec<Vec<f32>>,
    /// Index in `eval_goals` of the task's headline goal: the paper's "single difficult target
    /// point, equal to that used in HIRO" (paper.md, Experimental Details), on which Figure 3
    /// and `analyze`'s table report success.
    #[serde(default)]
    pub headline_goal: usize,
    pub success_rule: SuccessRule,
    pub success_threshold: f32,
    /// The Images tasks (reference §2, `_img` gins): the goal is handed to the agent relative to
    /// the current position, G_t = G_abs − s_t[idx], with G_abs = G_0 + s_0[idx] (the sampled or
    /// evaluation goal is relative to the start state). The reward is unchanged.
    #[serde(default)]
    pub relative_goal: bool,
}

impl TaskSpec {
    /// The headline evaluation goal (see `headline_goal`).
    pub fn headline(&self) -> Option<&[f32]> {
        self.eval_goals.get(self.headline_goal).map(|g| g.as_slice())
    }
    /// The absolute goal of an episode from its sampled/evaluation goal and first observation.
    pub fn absolute_goal(&self, goal: &[f32], first_obs: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(goal);
        if self.relative_goal {
            for (g, &i) in out.iter_mut().zip(&self.goal_indices) {
                *g += first_obs[i];
            }
        }
    }
    /// The goal as the agent sees it in state `obs` (relative for Images tasks).
    pub fn agent_goal(&self, absolute: &[f32], obs: &[f32], out: &mut [f32]) {
        out.copy_from_slice(absolute);
        if self.relative_goal {
            for (g, &i) in out.iter_mut().zip(&self.goal_indices) {
                *g -= obs[i];
            }
        }
    }
    /// ‖s[idx] − G‖ (reference §2: with 1e-10 inside the root).
    pub fn distance(&self, obs: &[f32], goal: &[f32]) -> f32 {
        let mut s = 1e-10f32;
        for (k, &i) in self.goal_indices.iter().enumerate() {
            let d = obs[i] - goal[k];
            s += d * d;
        }
        s.sqrt()
    }
    /// r_task = −‖s'[idx] − G‖ (reference §2).
    pub fn reward(&self, next_obs: &[f32], goal: &[f32]) -> f32 {
        -self.distance(next_obs, goal)
    }
    pub fn goal_dim(&self) -> usize {
        self.goal_indices.len()
    }
}

/// A maze as a grid of square cells (for geodesic distances and for drawing the walls).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct GridMap {
    /// Cell size in world units.
    pub cell: f32,
    /// World x, y of the centre of cell (row 0, column 0); rows follow +y, columns +x.
    pub x0: f32,
    pub y0: f32,
    pub rows: usize,
    pub cols: usize,
    /// Row-major: whether the cell is a wall (or otherwise impassable).
    pub blocked: Vec<bool>,
}

impl GridMap {
    /// The cell (row, col) holding world (x, y), if inside the grid.
    pub fn cell_of(&self, x: f32, y: f32) -> Option<(usize, usize)> {
        let c = ((x - self.x0) / self.cell + 0.5).floor();
        let r = ((y - self.y0) / self.cell + 0.5).floor();
        (r >= 0.0 && c >= 0.0 && (r as usize) < self.rows && (c as usize) < self.cols)
            .then_some((r as usize, c as usize))
    }
    pub fn is_blocked(&self, r: usize, c: usize) -> bool {
        self.blocked[r * self.cols + c]
    }
    /// Whether (x, y) is in a wall cell or outside the grid: no body can stand there.
    pub fn is_wall(&self, x: f32, y: f32) -> bool {
        self.cell_of(x, y).is_none_or(|(r, c)| self.is_blocked(r, c))
    }
    /// How far (x, y) is from the nearest wall cell or the grid's edge (0 in a wall or outside).
    pub fn wall_distance(&self, x: f32, y: f32) -> f32 {
        if self.is_wall(x, y) {
            return 0.0;
        }
        let h = self.cell / 2.0;
        let (left, bottom) = (self.x0 - h, self.y0 - h);
        let (right, top) = (left + self.cols as f32 * self.cell, bottom + self.rows as f32 * self.cell);
        let edge = (x - left).min(right - x).min(y - bottom).min(top - y);
        (0..self.rows * self.cols)
            .filter(|&i| self.blocked[i])
            .map(|i| {
                let cx = self.x0 + (i % self.cols) as f32 * self.cell;
                let cy = self.y0 + (i / self.cols) as f32 * self.cell;
                let dx = ((x - cx).abs() - h).max(0.0);
                let dy = ((y - cy).abs() - h).max(0.0);
                dx.hypot(dy)
            })
            .fold(edge, f32::min)
    }
    /// Whether the straight line from `a` to `b` touches a wall cell or leaves the grid (sampled
    /// every 1/64 of a cell, ends included): a body that heads straight for `b` meets a wall, and
    /// reaches it, if at all, only around one.
    pub fn line_blocked(&self, a: (f32, f32), b: (f32, f32)) -> bool {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = ((len / self.cell * 64.0).ceil() as usize).max(1);
        (0..=n).any(|i| {
            let s = i as f32 / n as f32;
            self.is_wall(a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1))
        })
    }
}

/// An axis-aligned rectangle in world x, y.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    pub x0: f32,
    pub y0: f32,
    pub x1: f32,
    pub y1: f32,
}

impl Rect {
    pub fn centred(x: f32, y: f32, hx: f32, hy: f32) -> Self {
        Self { x0: x - hx, y0: y - hy, x1: x + hx, y1: y + hy }
    }
}

/// What a top-down drawing of the world needs right now (`goalspace render`, figures).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub walls: Vec<Rect>,
    pub chasms: Vec<Rect>,
    /// Movable blocks at their current positions.
    pub blocks: Vec<Rect>,
    /// The agent's x, y.
    pub agent: [f32; 2],
}

/// Everything the agent and the learner may know about an environment.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EnvSpec {
    pub name: String,
    pub obs: ObsSpec,
    pub action: BoxSpace,
    pub episode_len: usize,
    pub task: TaskSpec,
    /// The maze's grid, for envs that are grid mazes.
    pub map: Option<GridMap>,
    /// The Images variant: the observation holds the top-down view and the networks do not see
    /// x, y (reference §1.4). Tables and figures count it as its own env.
    pub images: bool,
}

impl EnvSpec {
    /// A bare spec for tests and tools: `obs_dim` named, visible, unit-scaled dims (x,y = dims
    /// 0 and 1, no time feature), a `action_dim`-D action in [−1, 1], 2-D goals on x,y in
    /// [−1, 1], no map.
    pub fn synthetic(obs_dim: usize, action_dim: usize) -> Self {
        EnvSpec {
            name: "synthetic".into(),
            obs: ObsSpec {
                dim: obs_dim,
                names: (0..obs_dim).map(|i| format!("o{i}")).collect(),
                xy: [0, 1],
                time_index: None,
                mask: vec![1.0; obs_dim],
                half_range: vec![1.0; obs_dim],
                position_dims: vec![0, 1],
                position_half_range: vec![1.0, 1.0],
            },
            action: BoxSpace::symmetric(action_dim, 1.0),
            episode_len: 100,
            task: TaskSpec {
                goal_indices: vec![0, 1],
                train_goals: BoxSpace::symmetric(2, 1.0),
                eval_goals: vec![],
                headline_goal: 0,
                success_rule: SuccessRule::Final,
                success_threshold: 1.0,
                relative_goal: false,
            },
            map: None,
            images: false,
        }
    }
    pub fn obs_dim(&self) -> usize {
        self.obs.dim
    }
    pub fn action_dim(&self) -> usize {
        self.action.dim()
    }
}
