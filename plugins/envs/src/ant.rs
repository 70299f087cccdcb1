//! The ant and its mazes on rapier3d (reference §1.1 body, §1.3 mazes, §1.4 view, §2 tasks).
//!
//! The ant is one rapier multibody (reduced coordinates, like MuJoCo): a free root (the torso)
//! and eight revolute joints. Rapier's multibodies carry MuJoCo's per-dof `armature` and implicit
//! joint `damping` directly, so both are the reference's numbers, not approximations. Joint
//! torques are applied as equal and opposite body torques about the joint axis, which the
//! multibody maps exactly onto the joint's generalized force. Movable blocks are ordinary rigid
//! bodies with locked axes (Push, Block) or a limited prismatic joint to the world (Fall).

use crate::maze::{BlockKind, Cell, Maze, MazeLayout};
use crate::view::{self, ChannelOrder, Class, ViewMode};
use goalspace_core::{
    BoxSpace, Env, EnvSpec, Error, ObsSpec, PluginConfig, Rect, Result, Scene, SuccessRule, TaskSpec,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// The layout of a registered ant env, as a type (so each env name has its own config type).
pub trait AntLayout: Clone + std::fmt::Debug + Default + Send + Sync + 'static {
    const LAYOUT: MazeLayout;
}

macro_rules! layouts {
    ($($t:ident => $l:ident),*) => {$(
        #[derive(Clone, Debug, Default)]
        pub struct $t;
        impl AntLayout for $t {
            const LAYOUT: MazeLayout = MazeLayout::$l;
        }
    )*};
}
layouts!(MazeL => Maze, MazeReflectedL => MazeReflected, PushL => Push, FallL => Fall, BlockL => Block, BlockMazeL => BlockMaze);

/// The pose a reset perturbs (reference §1.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ResetPose {
    /// The XML's `init_qpos`: torso at 0.55, ankles at ±1 rad (57°), the standing pose. MuJoCo
    /// reaches it by itself from qpos0: its soft joint limits fling the ankles from 0 to 70° in
    /// 0.4 s and the ant stands at 0.6–0.8, sagging to 60° over 10 s. Rapier's hard limits stop
    /// the ankles at 30° instead and the ant crouches at 0.36, a pose the reference never shows,
    /// so this is the default.
    #[default]
    InitQpos,
    /// The model's qpos0 as the reference resets: torso at 0.75, every hinge at 0 (the ankles
    /// outside their ranges, pushed in by the limits).
    Qpos0,
}

impl ResetPose {
    /// Torso height and hinge angles in joint order (hip_1, ankle_1, …).
    pub fn pose(self) -> (f32, [f32; JOINTS]) {
        match self {
            ResetPose::InitQpos => (0.55, [0.0, 1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0]),
            ResetPose::Qpos0 => (TORSO_Z, [0.0; JOINTS]),
        }
    }
}

/// Settings of the ant envs; the layout comes from the env's name (`ant_maze`, `ant_push`, …).
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default, bound = "")]
#[schemars(bound = "")]
pub struct AntConfig<L: AntLayout = MazeL> {
    /// MAZE_SIZE_SCALING S (reference: 8 for the ant).
    pub scale: f32,
    /// MAZE_HEIGHT h: walls are h·S tall.
    pub height: f32,
    /// Steps per episode (reference: 500).
    pub episode_len: usize,
    /// `final` (reference) or `any`.
    pub success_rule: SuccessRule,
    /// An episode succeeds when the distance to the goal is below this (reference: 5).
    pub success_threshold: f32,
    /// Push and Fall: train on the evaluation goal only (`*_single.gin`) instead of the whole box.
    pub single_goal: bool,
    /// The Images variant: the 5×5×3 top-down view, x,y masked out of the networks, and goals
    /// relative to the agent (reference §1.4, §2 `_img` gins).
    pub images: bool,
    /// `reference` keeps the reference's truncation quirk; `exact` is true area overlap.
    pub view: ViewMode,
    /// `reference` (walls, chasms, blocks) or `paper` (walls, blocks, chasms).
    pub channels: ChannelOrder,
    /// `init_qpos` (standing, the default) or `qpos0` (the reference's literal reset pose).
    pub reset_pose: ResetPose,
    /// qpos noise U(±reset_pos_noise), qvel noise reset_vel_noise·N(0,1) (reference §1.1).
    pub reset_pos_noise: f32,
    /// Std of the Gaussian noise on every velocity at reset (reference: 0.1).
    pub reset_vel_noise: f32,
    /// Physics timestep (reference 0.02; MuJoCo integrates it with RK4).
    pub physics_dt: f32,
    /// Physics steps per env step (reference frame_skip 5).
    pub frame_skip: usize,
    /// Rapier's solver substeps per physics step (TGS); MuJoCo has no counterpart.
    pub solver_iterations: usize,
    /// Rapier's PGS iterations inside each substep: the light blocks need several to hold
    /// against walls while the ant pushes (cheap: the multibody dominates the cost).
    pub pgs_iterations: usize,
    /// Per hinge: reflected rotor inertia (reference armature 1) and viscous damping (1).
    pub armature: f32,
    /// Viscous damping of every hinge (reference: 1).
    pub joint_damping: f32,
    /// Sliding friction of every geom (reference 1).
    pub friction: f32,
    /// Geom density (reference 5).
    pub density: f32,
    /// Push's cell-sized block is made this much narrower per side for its contacts (see
    /// `build_world`); 0 is the reference's exact size, which jams in rapier.
    pub block_clearance: f32,
    /// Extra solver substeps for islands that hold a movable block (the blocks are 4500× lighter
    /// than the ant, which an iterative solver resolves slowly).
    pub block_solver_iterations: usize,
    /// Contact softness, natural frequency in Hz (rapier's soft constraints); 0 keeps rapier's
    /// defaults (30 Hz between bodies, 60 Hz against the fixed world).
    pub contact_hz: f32,
    /// Contact softness, damping ratio (rapier's default 10); used with `contact_hz`.
    pub contact_damping_ratio: f32,
    #[serde(skip)]
    _layout: std::marker::PhantomData<L>,
}

impl<L: AntLayout> Default for AntConfig<L> {
    fn default() -> Self {
        Self {
            scale: 8.0,
            height: 0.5,
            episode_len: 500,
            success_rule: SuccessRule::Final,
            success_threshold: 5.0,
            single_goal: false,
            images: false,
            view: ViewMode::Reference,
            channels: ChannelOrder::Reference,
            reset_pose: ResetPose::InitQpos,
            reset_pos_noise: 0.1,
            reset_vel_noise: 0.1,
            physics_dt: 0.02,
            frame_skip: 5,
            solver_iterations: 2,
            pgs_iterations: 8,
            armature: 1.0,
            joint_damping: 1.0,
            friction: 1.0,
            density: 5.0,
            block_clearance: 0.05,
            block_solver_iterations: 0,
            contact_hz: 0.0,
            contact_damping_ratio: 10.0,
            _layout: std::marker::PhantomData,
        }
    }
}

impl<L: AntLayout> PluginConfig for AntConfig<L> {
    fn validate(&self) -> Vec<(String, String)> {
        let mut p = Vec::new();
        let pos = |v: f32| v.is_finite() && v > 0.0;
        for (k, v) in [
            ("scale", self.scale),
            ("height", self.height),
            ("success_threshold", self.success_threshold),
            ("physics_dt", self.physics_dt),
            ("density", self.density),
            ("contact_damping_ratio", self.contact_damping_ratio),
        ] {
            if !pos(v) {
                p.push((k.into(), format!("must be a finite number > 0, got {v}")));
            }
        }
        for (k, v) in [
            ("reset_pos_noise", self.reset_pos_noise),
            ("reset_vel_noise", self.reset_vel_noise),
            ("armature", self.armature),
            ("joint_damping", self.joint_damping),
            ("friction", self.friction),
            ("block_clearance", self.block_clearance),
            ("contact_hz", self.contact_hz),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                p.push((k.into(), format!("must be a finite number ≥ 0, got {v}")));
            }
        }
        for (k, v) in [
            ("episode_len", self.episode_len),
            ("frame_skip", self.frame_skip),
            ("solver_iterations", self.solver_iterations),
            ("pgs_iterations", self.pgs_iterations),
        ] {
            if v == 0 {
                p.push((k.into(), "must be ≥ 1".into()));
            }
        }
        if self.single_goal && !matches!(L::LAYOUT, MazeLayout::Push | MazeLayout::Fall) {
            p.push(("single_goal".into(), "only ant_push and ant_fall have a single-goal variant".into()));
        }
        p
    }
}

/// Number of ant joints and the raw ant observation length (qpos 15 + qvel 14, reference §1.1).
pub const JOINTS: usize = 8;
pub const ANT_OBS: usize = 29;
/// Action index → joint index (joint order hip_1, ankle_1, …, hip_4, ankle_4): the reference's
/// actuator order is hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3.
pub const ACTION_TO_JOINT: [usize; 8] = [6, 7, 0, 1, 2, 3, 4, 5];
/// Torque bound (ctrlrange ±30, gear 1).
pub const MAX_TORQUE: f32 = 30.0;
const TORSO_Z: f32 = 0.75;
const LEG_R: f32 = 0.08;

/// Per leg (1..4): its direction in x,y, the ankle axis and the ankle range in degrees.
const LEGS: [([f32; 2], [f32; 2], [f32; 2]); 4] = [
    ([1.0, 1.0], [-1.0, 1.0], [30.0, 70.0]),
    ([-1.0, 1.0], [1.0, 1.0], [-70.0, -30.0]),
    ([-1.0, -1.0], [-1.0, 1.0], [-70.0, -30.0]),
    ([1.0, -1.0], [1.0, 1.0], [30.0, 70.0]),
];

/// Collision groups (reference §1.1: the ant's geoms have conaffinity 0, so they touch the world
/// but never each other). G1 ant, G2 walls, platforms and the Fall block, G3 floor, G4 the blocks
/// that cannot move in z. Those have no z dof in the reference either, so the floor can exert no
/// force on them there; in rapier a contact on a locked axis pins the block instead, so the floor
/// is left out of their contacts.
fn groups(m: Group, f: Group) -> InteractionGroups {
    InteractionGroups::new(m, f, InteractionTestMode::And)
}
fn ant_groups() -> InteractionGroups {
    groups(Group::GROUP_1, Group::GROUP_2 | Group::GROUP_3 | Group::GROUP_4)
}
fn world_groups() -> InteractionGroups {
    groups(Group::GROUP_2, Group::ALL)
}
fn floor_groups() -> InteractionGroups {
    groups(Group::GROUP_3, Group::GROUP_1 | Group::GROUP_2)
}
fn planar_block_groups() -> InteractionGroups {
    groups(Group::GROUP_4, Group::GROUP_1 | Group::GROUP_2 | Group::GROUP_4)
}

#[derive(Clone, Serialize, Deserialize)]
struct Handles {
    torso: RigidBodyHandle,
    /// Parent and child body of each joint, in joint order, and the axis in the parent's frame.
    joints: Vec<(RigidBodyHandle, RigidBodyHandle, [f32; 3])>,
    /// Movable blocks: body, kind, half-extents.
    blocks: Vec<(RigidBodyHandle, BlockKind, [f32; 3])>,
}

#[derive(Serialize, Deserialize)]
struct State {
    world: PhysicsWorld,
    handles: Handles,
    t: u32,
}

/// An ant maze env (`ant_maze`, `ant_push`, `ant_fall`, `ant_block`, `ant_block_maze`,
/// `ant_maze_reflected`).
pub struct AntMaze {
    spec: EnvSpec,
    pub maze: Maze,
    cfg: AntConfig,
    st: State,
    /// Static objects of the view: (x, y, channel).
    view_static: Vec<(f32, f32, usize)>,
    torques: [f32; JOINTS],
}

impl AntMaze {
    pub fn new<L: AntLayout>(cfg: AntConfig<L>) -> Result<Self> {
        let layout = L::LAYOUT;
        // One concrete config type inside; the layout is kept in `maze`.
        let cfg = convert(cfg);
        let maze = Maze::new(layout, cfg.scale, cfg.height);
        let spec = spec_for(&maze, &cfg);
        let view_static = if cfg.images {
            let mut v = Vec::new();
            for (i, j) in maze.cells(|c| c == Cell::Wall) {
                let (x, y) = maze.cell_center(i, j);
                v.push((x, y, cfg.channels.channel(Class::Wall)));
            }
            for (i, j) in maze.cells(|c| c == Cell::Chasm) {
                let (x, y) = maze.cell_center(i, j);
                v.push((x, y, cfg.channels.channel(Class::Chasm)));
            }
            v
        } else {
            Vec::new()
        };
        let (world, handles) = build_world(&maze, &cfg, None);
        Ok(Self { spec, maze, cfg, st: State { world, handles, t: 0 }, view_static, torques: [0.0; JOINTS] })
    }

    /// Torso position.
    pub fn torso(&self) -> [f32; 3] {
        self.st.world.bodies[self.st.handles.torso].translation().to_array()
    }

    /// Current block centres.
    pub fn blocks(&self) -> Vec<[f32; 3]> {
        self.st
            .handles
            .blocks
            .iter()
            .map(|(h, _, _)| self.st.world.bodies[*h].translation().to_array())
            .collect()
    }

    /// Joint angles (radians) in joint order, read from the multibody coordinates.
    pub fn joint_angles(&self) -> [f32; JOINTS] {
        let mut q = [0.0; JOINTS];
        for (k, (_, child, _)) in self.st.handles.joints.iter().enumerate() {
            let (mb, link) = self.link(*child);
            q[k] = mb.link(link).expect("ant link").joint.coords()[3];
        }
        q
    }

    fn link(&self, child: RigidBodyHandle) -> (&Multibody, usize) {
        let id = self.st.world.multibody_joints.rigid_body_link(child).expect("ant link");
        let mb = self.st.world.multibody_joints.get_multibody(id.multibody).expect("ant multibody");
        (mb, id.id)
    }

    /// Put the torso at (x, y) with zero velocity and the legs unchanged (tests, rendering).
    pub fn set_xy(&mut self, x: f32, y: f32) {
        let w = &mut self.st.world;
        let id = *w.multibody_joints.rigid_body_link(self.st.handles.torso).expect("torso");
        let mut pose = *w.bodies[self.st.handles.torso].position();
        pose.translation.x = x;
        pose.translation.y = y;
        w.bodies[self.st.handles.torso].set_position(pose, true);
        let mb = w.multibody_joints.get_multibody_mut(id.multibody).expect("ant");
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&w.bodies, true);
        mb.update_rigid_bodies(&mut w.bodies, true);
    }

    /// Put a movable block's centre at (x, y) (tests).
    pub fn set_block_xy(&mut self, k: usize, x: f32, y: f32) {
        let h = self.st.handles.blocks[k].0;
        let b = &mut self.st.world.bodies[h];
        let mut t = b.translation();
        t.x = x;
        t.y = y;
        b.set_translation(t, true);
    }

    /// Give the torso a linear velocity (tests: shove the ant into a wall or a block).
    pub fn set_torso_velocity(&mut self, v: [f32; 3]) {
        let w = &mut self.st.world;
        let id = *w.multibody_joints.rigid_body_link(self.st.handles.torso).expect("torso");
        let mb = w.multibody_joints.get_multibody_mut(id.multibody).expect("ant");
        let mut gv = mb.generalized_velocity_mut();
        for (i, x) in v.iter().enumerate() {
            gv[i] = *x;
        }
    }

    /// The observation of the current state.
    pub fn observe(&self, obs: &mut [f32]) {
        self.write_obs(obs)
    }

    fn block_xyz(&self, k: usize) -> [f32; 3] {
        self.st.world.bodies[self.st.handles.blocks[k].0].translation().to_array()
    }

    /// The observation, written in place (no allocation: this runs every env step).
    fn write_obs(&self, obs: &mut [f32]) {
        let w = &self.st.world;
        let torso = &w.bodies[self.st.handles.torso];
        let p = torso.translation();
        let q = *torso.rotation();
        let id = w.multibody_joints.rigid_body_link(self.st.handles.torso).expect("torso");
        let mb = w.multibody_joints.get_multibody(id.multibody).expect("ant");
        let gv = mb.generalized_velocity();
        obs[..3].copy_from_slice(&[p.x, p.y, p.z]);
        let mut i = 3;
        // Block tasks observe the block's x,y,z right after the torso position (reference §1.3).
        if matches!(self.maze.layout, MazeLayout::Block | MazeLayout::BlockMaze) {
            for k in 0..self.st.handles.blocks.len() {
                obs[i..i + 3].copy_from_slice(&self.block_xyz(k));
                i += 3;
            }
        }
        obs[i..i + 4].copy_from_slice(&[q.w, q.x, q.y, q.z]);
        i += 4;
        // Joint angles, then (after the torso velocities) joint velocities.
        let vel0 = i + JOINTS + 6;
        for (k, (_, child, _)) in self.st.handles.joints.iter().enumerate() {
            let cid = w.multibody_joints.rigid_body_link(*child).expect("link");
            let link = mb.link(cid.id).expect("link");
            obs[i + k] = link.joint.coords()[3];
            obs[vel0 + k] = gv[link.assembly_id()];
        }
        i += JOINTS;
        let v = torso.linvel();
        // MuJoCo's free joint: linear velocity in the world frame, angular in the body frame.
        let wl = q.inverse() * torso.angvel();
        obs[i..i + 6].copy_from_slice(&[v.x, v.y, v.z, wl.x, wl.y, wl.z]);
        i += 6 + JOINTS;
        if self.cfg.images {
            let v = &mut obs[i..i + view::LEN];
            v.fill(0.0);
            let s = self.cfg.scale;
            for &(x, y, ch) in &self.view_static {
                view::add_object(v, self.cfg.view, s, [p.x, p.y], [x, y], ch);
            }
            let ch = self.cfg.channels.channel(Class::Block);
            for k in 0..self.st.handles.blocks.len() {
                let b = self.block_xyz(k);
                view::add_object(v, self.cfg.view, s, [p.x, p.y], [b[0], b[1]], ch);
            }
            i += view::LEN;
        }
        obs[i] = self.st.t as f32 * 0.001;
    }
}

/// Re-type a config (the const parameter only picks the defaults).
fn convert<L: AntLayout>(c: AntConfig<L>) -> AntConfig {
    AntConfig {
        scale: c.scale,
        height: c.height,
        episode_len: c.episode_len,
        success_rule: c.success_rule,
        success_threshold: c.success_threshold,
        single_goal: c.single_goal,
        images: c.images,
        view: c.view,
        channels: c.channels,
        reset_pose: c.reset_pose,
        reset_pos_noise: c.reset_pos_noise,
        reset_vel_noise: c.reset_vel_noise,
        physics_dt: c.physics_dt,
        frame_skip: c.frame_skip,
        solver_iterations: c.solver_iterations,
        pgs_iterations: c.pgs_iterations,
        armature: c.armature,
        joint_damping: c.joint_damping,
        friction: c.friction,
        density: c.density,
        block_clearance: c.block_clearance,
        block_solver_iterations: c.block_solver_iterations,
        contact_hz: c.contact_hz,
        contact_damping_ratio: c.contact_damping_ratio,
        _layout: std::marker::PhantomData,
    }
}

fn spec_for(maze: &Maze, cfg: &AntConfig) -> EnvSpec {
    let layout = maze.layout;
    let blocks_observed = matches!(layout, MazeLayout::Block | MazeLayout::BlockMaze);
    let mut names: Vec<String> = ["x", "y", "z"].map(String::from).to_vec();
    let mut half: Vec<f32> = vec![10.0, 10.0, 0.5];
    if blocks_observed {
        names.extend(["block_x", "block_y", "block_z"].map(String::from));
        half.extend([10.0, 10.0, 0.5]);
    }
    let off = names.len();
    names.extend(["qw", "qx", "qy", "qz"].map(String::from));
    half.extend([1.0; 4]);
    for l in 1..=4 {
        names.push(format!("hip_{l}"));
        names.push(format!("ankle_{l}"));
        half.extend([0.5, 0.3]);
    }
    names.extend(["vx", "vy", "vz", "wx", "wy", "wz"].map(String::from));
    half.extend([1.0; 6]);
    for l in 1..=4 {
        names.push(format!("hip_{l}_vel"));
        names.push(format!("ankle_{l}_vel"));
        half.extend([1.0; 2]);
    }
    if cfg.images {
        for r in 0..view::SIDE {
            for c in 0..view::SIDE {
                for ch in ["wall", "chasm", "block"] {
                    let ch = match (cfg.channels, ch) {
                        (ChannelOrder::Paper, "chasm") => "block",
                        (ChannelOrder::Paper, "block") => "chasm",
                        _ => ch,
                    };
                    names.push(format!("view_{r}_{c}_{ch}"));
                    half.push(1.0);
                }
            }
        }
    }
    names.push("time".into());
    half.push(1.0);
    let dim = names.len();
    let mut mask = vec![1.0; dim];
    if cfg.images {
        mask[0] = 0.0;
        mask[1] = 0.0;
    }
    // hiro_orig: qpos[0:15] (reference §2: x,y ±10, z ±0.5, quaternion ±1, hips ±0.5, ankles ±0.3).
    let position_dims: Vec<usize> = (0..3).chain(off..off + 12).collect();
    let position_half_range: Vec<f32> = position_dims.iter().map(|&i| half[i]).collect();
    let k = cfg.scale / 8.0;
    let b2 = |x0: f32, x1: f32, y0: f32, y1: f32| BoxSpace::new(vec![x0 * k, y0 * k], vec![x1 * k, y1 * k]);
    let v2 = |g: &[[f32; 2]]| g.iter().map(|p| vec![p[0] * k, p[1] * k]).collect::<Vec<_>>();
    let (goal_indices, mut train, mut eval) = match layout {
        MazeLayout::Maze => {
            (vec![0, 1], b2(-4.0, 20.0, -4.0, 20.0), v2(&[[16.0, 0.0], [16.0, 16.0], [0.0, 16.0]]))
        }
        MazeLayout::MazeReflected => {
            (vec![0, 1], b2(-4.0, 20.0, -4.0, 20.0), v2(&[[0.0, 16.0], [16.0, 16.0], [16.0, 0.0]]))
        }
        MazeLayout::Push => (vec![0, 1], b2(-16.0, 16.0, -4.0, 20.0), v2(&[[0.0, 19.0]])),
        MazeLayout::Fall => (
            vec![0, 1, 2],
            BoxSpace::new(vec![-4.0 * k, -4.0 * k, 0.0], vec![12.0 * k, 28.0 * k, 5.0]),
            vec![vec![0.0, 27.0 * k, 4.5]],
        ),
        MazeLayout::Block => {
            (vec![3, 4], b2(-4.0, 20.0, -4.0, 20.0), v2(&[[16.0, 0.0], [16.0, 16.0], [0.0, 16.0]]))
        }
        MazeLayout::BlockMaze => {
            (vec![3, 4], b2(-4.0, 12.0, -4.0, 20.0), v2(&[[8.0, 0.0], [8.0, 16.0], [0.0, 16.0]]))
        }
    };
    // The paper's single hard goal (Experimental Details; HIRO's): the far end of the corridor
    // ((0,16), or (16,0) in the ∩ maze), the target region behind the block (Push (0,19)), across
    // the chasm (Fall), diagonally opposite the ant (Block (16,16)), the corridor's end (BlockMaze).
    let headline_goal = match layout {
        MazeLayout::Maze | MazeLayout::MazeReflected | MazeLayout::BlockMaze => 2,
        MazeLayout::Block => 1,
        MazeLayout::Push | MazeLayout::Fall => 0,
    };
    if cfg.images && layout == MazeLayout::Fall {
        // ant_fall_multi_img.gin: (0, 27, 0) relative to the start (reference §2).
        eval = vec![vec![0.0, 27.0 * k, 0.0]];
    }
    if cfg.single_goal {
        train = BoxSpace::new(eval[0].clone(), eval[0].clone());
    }
    let name = match layout {
        MazeLayout::Maze => "ant_maze",
        MazeLayout::MazeReflected => "ant_maze_reflected",
        MazeLayout::Push => "ant_push",
        MazeLayout::Fall => "ant_fall",
        MazeLayout::Block => "ant_block",
        MazeLayout::BlockMaze => "ant_block_maze",
    };
    let obs = ObsSpec {
        dim,
        names,
        xy: [0, 1],
        time_index: Some(dim - 1),
        mask,
        half_range: half,
        position_dims,
        position_half_range,
    };
    obs.check();
    EnvSpec {
        name: name.into(),
        obs,
        action: BoxSpace::symmetric(JOINTS, MAX_TORQUE),
        episode_len: cfg.episode_len,
        task: TaskSpec {
            goal_indices,
            train_goals: train,
            eval_goals: eval,
            headline_goal,
            success_rule: cfg.success_rule,
            success_threshold: cfg.success_threshold,
            relative_goal: cfg.images,
        },
        map: Some(maze.grid_map()),
        images: cfg.images,
    }
}

/// Reset noise of the ant's generalized coordinates (reference §1.1).
struct Init {
    pos: [f32; 3],
    quat: [f32; 4],
    hinges: [f32; JOINTS],
    /// Root linear (world), root angular, then the 8 hinge velocities.
    vel: [f32; 14],
}

fn v3(a: [f32; 3]) -> Vector {
    Vector::new(a[0], a[1], a[2])
}

fn build_world(maze: &Maze, cfg: &AntConfig, init: Option<&Init>) -> (PhysicsWorld, Handles) {
    let mut w = PhysicsWorld::new();
    w.gravity = Vector::new(0.0, 0.0, -9.81);
    w.integration_parameters.dt = cfg.physics_dt;
    w.integration_parameters.num_solver_iterations = cfg.solver_iterations;
    w.integration_parameters.num_internal_pgs_iterations = cfg.pgs_iterations;
    if cfg.contact_hz > 0.0 {
        let soft = rapier3d::dynamics::SpringCoefficients::new(cfg.contact_hz, cfg.contact_damping_ratio);
        w.integration_parameters.contact_softness = soft;
        w.integration_parameters.static_contact_softness = soft;
    }
    let (s, h) = (cfg.scale, cfg.height);
    let off = maze.height_offset();

    // The world: floor, walls, Fall's platforms (reference §1.3), all on one fixed body.
    let ground = w.insert_body(RigidBodyBuilder::fixed());
    let ext = maze.extent();
    let (cx, cy) = ((ext[0] + ext[2]) / 2.0, (ext[1] + ext[3]) / 2.0);
    let half = (ext[2] - ext[0]).max(ext[3] - ext[1]) / 2.0 + 40.0;
    let wc = |b: ColliderBuilder| b.friction(cfg.friction).collision_groups(world_groups());
    w.insert_collider(
        wc(ColliderBuilder::cuboid(half, half, 1.0).translation(Vector::new(cx, cy, -1.0)))
            .collision_groups(floor_groups()),
        Some(ground),
    );
    for b in maze.wall_boxes() {
        w.insert_collider(
            wc(ColliderBuilder::cuboid(b.half[0], b.half[1], b.half[2]).translation(v3(b.center))),
            Some(ground),
        );
    }
    if off > 0.0 {
        for (i, j) in maze.cells(|c| c != Cell::Chasm) {
            let (x, y) = maze.cell_center(i, j);
            w.insert_collider(
                wc(ColliderBuilder::cuboid(s / 2.0, s / 2.0, h * s / 2.0).translation(Vector::new(
                    x,
                    y,
                    h * s / 2.0,
                ))),
                Some(ground),
            );
        }
    }

    // Movable blocks (reference §1.3 table).
    let mut blocks = Vec::new();
    let mut add_block = |w: &mut PhysicsWorld, kind: BlockKind, x: f32, y: f32| {
        let (half, z, mass) = match kind {
            BlockKind::XY => ([s / 2.0, s / 2.0, h * s / 2.0], off + h * s / 2.0, 0.0002),
            BlockKind::YZ => ([0.99 * s / 2.0, 0.99 * s / 2.0, h * s / 2.0], off + h * s / 2.0, 0.001),
            BlockKind::SpinXY => {
                ([0.1 * s / 2.0, 0.1 * s / 2.0, 0.1 * h * s / 2.0], off + 0.1 * h * s / 2.0, 0.0002)
            }
        };
        let body = match kind {
            BlockKind::XY => {
                RigidBodyBuilder::dynamic().enabled_translations(true, true, false).lock_rotations()
            }
            BlockKind::YZ => RigidBodyBuilder::dynamic().lock_rotations(),
            // The ball joint of SpinXY: only the spin about z survives, as the floor (left out of
            // its contacts, see `groups`) would stop it tipping.
            BlockKind::SpinXY => RigidBodyBuilder::dynamic()
                .enabled_translations(true, true, false)
                .enabled_rotations(false, false, true),
        }
        .translation(Vector::new(x, y, z))
        .additional_solver_iterations(cfg.block_solver_iterations)
        .can_sleep(false);
        let g = if kind == BlockKind::YZ { world_groups() } else { planar_block_groups() };
        // A cell-sized block's faces coincide with the corridor walls; rapier then builds
        // edge-edge contacts with diagonal normals that jam it. A small clearance (wider than the
        // contact prediction distance) keeps the faces apart; the YZ block has 0.04 already.
        let c = if kind == BlockKind::XY { cfg.block_clearance } else { 0.0 };
        let col =
            wc(ColliderBuilder::cuboid(half[0] - c, half[1] - c, half[2]).mass(mass)).collision_groups(g);
        let (hb, _) = w.insert(body, col);
        if kind == BlockKind::YZ {
            // Slide y in [−S, S] and z in [−offset, 0] from the start, x and rotations locked.
            let j = GenericJointBuilder::new(JointAxesMask::LIN_X | JointAxesMask::ANG_AXES)
                .local_anchor1(Vector::new(x, y, z))
                .local_anchor2(Vector::ZERO)
                .limits(JointAxis::LinY, [-s, s])
                .limits(JointAxis::LinZ, [-off, 0.0]);
            w.insert_impulse_joint(ground, hb, j);
        }
        blocks.push((hb, kind, half));
    };
    for (i, j) in maze.cells(|c| matches!(c, Cell::Movable(_))) {
        if let Cell::Movable(kind) = maze.grid[i][j] {
            let (x, y) = maze.cell_center(i, j);
            add_block(&mut w, kind, x, y);
        }
    }
    if matches!(maze.layout, MazeLayout::Block | MazeLayout::BlockMaze) {
        // put_spin_near_agent: the SpinXY block at the start cell shifted by +0.25·S in x.
        add_block(&mut w, BlockKind::SpinXY, 0.25 * s, 0.0);
    }

    // The ant (reference §1.1). Bodies are placed for zero hinge angles around the torso's pose.
    let (z0, h0) = cfg.reset_pose.pose();
    let zero = Init { pos: [0.0, 0.0, z0 + off], quat: [1.0, 0.0, 0.0, 0.0], hinges: h0, vel: [0.0; 14] };
    let init = init.unwrap_or(&zero);
    let q = init.quat;
    let rot = Rotation::from_xyzw(q[1], q[2], q[3], q[0]).normalize();
    let torso_pose = Pose::from_parts(v3(init.pos), rot);
    let ac =
        |b: ColliderBuilder| b.density(cfg.density).friction(cfg.friction).collision_groups(ant_groups());
    let dynamic = |local: Vector| {
        let p = torso_pose * Pose::from_translation(local);
        RigidBodyBuilder::dynamic().pose(p).can_sleep(false)
    };
    let torso = w.insert_body(dynamic(Vector::ZERO));
    w.insert_collider(ac(ColliderBuilder::ball(0.25)), Some(torso));
    let mut joints = Vec::new();
    for (dir, axis, range) in LEGS {
        let d = Vector::new(dir[0], dir[1], 0.0);
        // The torso holds the first leg segment (its body has no joint).
        w.insert_collider(
            ac(ColliderBuilder::capsule_from_endpoints(Vector::ZERO, 0.2 * d, LEG_R)),
            Some(torso),
        );
        let aux = w.insert_body(dynamic(0.2 * d));
        w.insert_collider(
            ac(ColliderBuilder::capsule_from_endpoints(Vector::ZERO, 0.2 * d, LEG_R)),
            Some(aux),
        );
        let shin = w.insert_body(dynamic(0.4 * d));
        w.insert_collider(
            ac(ColliderBuilder::capsule_from_endpoints(Vector::ZERO, 0.4 * d, LEG_R)),
            Some(shin),
        );
        let hip = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(0.2 * d)
            .local_anchor2(Vector::ZERO)
            .limits([(-30f32).to_radians(), 30f32.to_radians()]);
        w.insert_multibody_joint(torso, aux, hip).expect("hip joint");
        let ax = Vector::new(axis[0], axis[1], 0.0).normalize();
        let ankle = RevoluteJointBuilder::new(ax)
            .local_anchor1(0.2 * d)
            .local_anchor2(Vector::ZERO)
            .limits([range[0].to_radians(), range[1].to_radians()]);
        w.insert_multibody_joint(aux, shin, ankle).expect("ankle joint");
        joints.push((torso, aux, [0.0, 0.0, 1.0]));
        joints.push((aux, shin, ax.to_array()));
    }
    // Armature and damping per hinge dof, none on the free root (reference §1.1 defaults).
    let id = *w.multibody_joints.rigid_body_link(torso).expect("torso link");
    let children: Vec<RigidBodyHandle> = joints.iter().map(|j| j.1).collect();
    let assembly: Vec<usize> = children
        .iter()
        .map(|c| {
            let l = w.multibody_joints.rigid_body_link(*c).expect("link").id;
            w.multibody_joints.get_multibody(id.multibody).unwrap().link(l).unwrap().assembly_id()
        })
        .collect();
    let mb = w.multibody_joints.get_multibody_mut(id.multibody).expect("ant");
    mb.set_self_contacts_enabled(false);
    mb.forward_kinematics(&w.bodies, true);
    let n = mb.ndofs();
    mb.damping_mut().fill(0.0);
    mb.armature_mut().fill(0.0);
    let mut disp = vec![0.0; n];
    for (k, &a) in assembly.iter().enumerate() {
        mb.damping_mut()[a] = cfg.joint_damping;
        mb.armature_mut()[a] = cfg.armature;
        disp[a] = init.hinges[k];
    }
    mb.apply_displacements(&disp);
    mb.forward_kinematics(&w.bodies, false);
    mb.update_rigid_bodies(&mut w.bodies, true);
    {
        let mut gv = mb.generalized_velocity_mut();
        gv.fill(0.0);
        for i in 0..6 {
            gv[i] = init.vel[i];
        }
        for (k, &a) in assembly.iter().enumerate() {
            gv[a] = init.vel[6 + k];
        }
    }
    (w, Handles { torso, joints, blocks })
}

impl Env for AntMaze {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng, obs: &mut [f32]) {
        let (pn, vn) = (self.cfg.reset_pos_noise, self.cfg.reset_vel_noise);
        let mut u = || if pn > 0.0 { rng.gen_range(-pn..pn) } else { 0.0 };
        let off = self.maze.height_offset();
        // pose + U(±0.1) on all 15 coordinates (the quaternion renormalized), qvel = 0.1·N(0,1).
        let (z0, h0) = self.cfg.reset_pose.pose();
        let pos = [u(), u(), z0 + off + u()];
        let quat = [1.0 + u(), u(), u(), u()];
        let mut hinges = h0;
        hinges.iter_mut().for_each(|h| *h += u());
        let mut vel = [0.0; 14];
        vel.iter_mut().for_each(|v| *v = vn * goalspace_core::normal(rng));
        let init = Init { pos, quat, hinges, vel };
        let (world, handles) = build_world(&self.maze, &self.cfg, Some(&init));
        self.st = State { world, handles, t: 0 };
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) {
        for (a, &j) in action.iter().zip(&ACTION_TO_JOINT) {
            self.torques[j] = a.clamp(-MAX_TORQUE, MAX_TORQUE);
        }
        for _ in 0..self.cfg.frame_skip {
            let w = &mut self.st.world;
            for (k, (parent, child, axis)) in self.st.handles.joints.iter().enumerate() {
                let a = *w.bodies[*parent].rotation() * v3(*axis) * self.torques[k];
                w.bodies[*child].add_torque(a, true);
                w.bodies[*parent].add_torque(-a, true);
            }
            w.step();
            for (parent, child, _) in &self.st.handles.joints {
                w.bodies[*parent].reset_torques(false);
                w.bodies[*child].reset_torques(false);
            }
        }
        self.st.t += 1;
        self.write_obs(obs);
    }

    fn save_state(&self) -> Vec<u8> {
        goalspace_core::to_bytes(&self.st)
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<()> {
        let st: State = goalspace_core::from_bytes(bytes, "ant state")?;
        if st.handles.blocks.len() != self.st.handles.blocks.len() {
            return Err(Error::config("env", "the saved ant state belongs to another maze"));
        }
        self.st = st;
        Ok(())
    }

    fn scene(&self) -> Option<Scene> {
        let hs = self.cfg.scale / 2.0;
        let rects = |cells: Vec<(usize, usize)>| {
            cells
                .into_iter()
                .map(|(i, j)| {
                    let (x, y) = self.maze.cell_center(i, j);
                    Rect::centred(x, y, hs, hs)
                })
                .collect()
        };
        let blocks = self
            .st
            .handles
            .blocks
            .iter()
            .map(|(h, _, half)| {
                let p = self.st.world.bodies[*h].translation();
                Rect::centred(p.x, p.y, half[0], half[1])
            })
            .collect();
        let t = self.torso();
        Some(Scene {
            walls: rects(self.maze.cells(|c| c == Cell::Wall)),
            chasms: rects(self.maze.cells(|c| c == Cell::Chasm)),
            blocks,
            agent: [t[0], t[1]],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ant<L: AntLayout>(images: bool) -> AntMaze {
        AntMaze::new(AntConfig::<L> { images, ..Default::default() }).unwrap()
    }

    fn limits(k: usize) -> (f32, f32) {
        let d = |x: f32| x.to_radians();
        match k {
            0 | 2 | 4 | 6 => (d(-30.0), d(30.0)),
            1 | 7 => (d(30.0), d(70.0)),
            _ => (d(-70.0), d(-30.0)),
        }
    }

    #[test]
    fn dropped_ant_settles_upright_at_a_stable_height() {
        // (pose, start height, settled range): standing from init_qpos (MuJoCo, same model from
        // qpos0: 0.59 after 10 s, ankles sagging through 60°), crouched on the 30° ankle limits
        // from qpos0 (0.566·sin 30° + 0.08 ≈ 0.363).
        for (pose, z0, lo_ok, hi_ok) in
            [(ResetPose::InitQpos, 0.55, 0.50, 0.62), (ResetPose::Qpos0, 0.75, 0.34, 0.39)]
        {
            let mut e = AntMaze::new(AntConfig::<MazeL> { reset_pose: pose, ..Default::default() }).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            let mut o = vec![0.0; 30];
            e.reset(&mut rng, &mut o);
            assert!((o[2] - z0).abs() <= 0.1, "start height {}", o[2]);
            let mut zs = Vec::new();
            for _ in 0..100 {
                e.step(&[0.0; 8], &mut o);
                zs.push(o[2]);
            }
            let tail = &zs[50..];
            let (lo, hi) = tail.iter().fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
            println!("{pose:?}: settled torso height {lo:.4}..{hi:.4}");
            assert!(lo > lo_ok && hi < hi_ok, "{pose:?}: settled height {lo}..{hi}");
            assert!(hi - lo < 5e-3, "{pose:?}: not at rest: {lo}..{hi}");
            assert!(o[3] > 0.99, "{pose:?}: not upright: quaternion w = {}", o[3]);
            assert!(o[15..21].iter().all(|v| v.abs() < 0.05), "{pose:?}: moving: {:?}", &o[15..21]);
        }
    }

    #[test]
    fn joint_angles_stay_within_limits_under_maximal_torques() {
        let mut e = ant::<MazeL>(false);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut o = vec![0.0; 30];
        e.reset(&mut rng, &mut o);
        let mut worst = 0.0f32;
        let mut moved = [false; 8];
        for t in 0..600 {
            // Bang-bang ±30 on every actuator, switching with different periods.
            let a: Vec<f32> = (0..8).map(|k| if (t / (3 + k)) % 2 == 0 { 30.0 } else { -30.0 }).collect();
            e.step(&a, &mut o);
            for k in 0..8 {
                let (lo, hi) = limits(k);
                let q = o[7 + k];
                worst = worst.max(lo - q).max(q - hi);
                moved[k] |= (q - lo).abs() < 0.05 || (q - hi).abs() < 0.05;
            }
            assert!(o.iter().all(|v| v.is_finite()));
        }
        println!("largest limit violation {worst:.4} rad");
        assert!(worst < 0.1, "a joint left its range by {worst} rad");
        assert!(moved.iter().all(|m| *m), "every joint should reach a limit: {moved:?}");
    }

    #[test]
    fn torque_turns_the_joint_it_names() {
        // From a settled pose, compare one step with a single positive torque against one step
        // with none: the joint named by the reference's actuator order moves most, and forward.
        let mut e = ant::<MazeL>(false);
        let mut o = vec![0.0; 30];
        for _ in 0..20 {
            e.step(&[0.0; 8], &mut o);
        }
        let snap = e.save_state();
        let mut base = vec![0.0; 30];
        e.step(&[0.0; 8], &mut base);
        for (a_idx, &j) in ACTION_TO_JOINT.iter().enumerate() {
            e.load_state(&snap).unwrap();
            // Ankles rest on a limit (30° for legs 1 and 4, −30° for 2 and 3): drive them away.
            let (_, hi) = limits(j);
            let sign = if j % 2 == 1 && (base[7 + j] - hi).abs() < 0.05 { -1.0 } else { 1.0 };
            let mut a = [0.0; 8];
            a[a_idx] = 10.0 * sign;
            e.step(&a, &mut o);
            let d: Vec<f32> = (0..8).map(|k| o[7 + k] - base[7 + k]).collect();
            let k_max = (0..8).max_by(|&x, &y| d[x].abs().total_cmp(&d[y].abs())).unwrap();
            assert_eq!(k_max, j, "action {a_idx} moved joint {k_max} most, deltas {d:?}");
            assert!(d[j] * sign > 0.0, "torque {} turned joint {j} the wrong way: {}", 10.0 * sign, d[j]);
        }
    }

    #[test]
    fn torso_never_crosses_a_wall() {
        // Corridor end (16, 0); the wall cell right of it is centred at (24, 0): its face is x = 20.
        let mut e = ant::<MazeL>(false);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut o = vec![0.0; 30];
        e.reset(&mut rng, &mut o);
        e.set_xy(16.0, 0.0);
        let mut max_x = f32::MIN;
        for t in 0..300 {
            if t % 5 == 0 {
                e.set_torso_velocity([8.0, 0.0, 0.0]);
            }
            let a: Vec<f32> = (0..8).map(|_| rng.gen_range(-30.0..30.0)).collect();
            e.step(&a, &mut o);
            max_x = max_x.max(o[0]);
            assert!(o[0] + 0.25 < 20.05, "torso crossed the wall face at step {t}: x = {}", o[0]);
        }
        assert!(max_x > 19.0, "the ant should have reached the wall (max x {max_x})");
    }

    #[test]
    fn push_block_moves_when_the_ant_walks_into_it() {
        let mut e = ant::<PushL>(false);
        let mut o = vec![0.0; 30];
        let b0 = e.blocks()[0];
        assert_eq!(b0, [0.0, 8.0, 2.0]);
        e.set_xy(0.0, 1.5);
        let mut max_y = 0.0f32;
        for t in 0..120 {
            // A hard shove (the torso's velocity reset to 3 m/s every third step, more than its
            // ±30 torques can produce) drives the ant up the corridor, through the block's cell
            // and into the wall beyond.
            if t % 3 == 0 {
                e.set_torso_velocity([0.0, 3.0, 0.0]);
            }
            e.step(&[0.0; 8], &mut o);
            max_y = max_y.max(e.blocks()[0][1]);
        }
        let b1 = e.blocks()[0];
        println!("block moved from {b0:?} to {b1:?}; furthest y {max_y}");
        assert!(b1[1] - b0[1] > 4.0, "block did not move: {b1:?}");
        // The wall at (0, 24) stops it at y = 16 (its face is y = 20); under this shove the light
        // block is squeezed into the wall by at most ~0.6 (4 m/s shoves push it through: the
        // block is 4500× lighter than the ant).
        assert!(max_y < 16.8, "block pushed through the wall: y = {max_y}");
        assert!((b1[2] - 2.0).abs() < 1e-4, "XY block left its plane");
    }

    #[test]
    fn fall_block_over_the_chasm_drops_to_form_a_bridge() {
        let mut e = ant::<FallL>(false);
        let mut o = vec![0.0; 30];
        e.observe(&mut o);
        assert!((o[2] - 4.55).abs() < 1e-5, "torso starts at init_qpos's 0.55 + 4");
        for _ in 0..20 {
            e.step(&[0.0; 8], &mut o);
        }
        let b0 = e.blocks()[0];
        assert!((b0[2] - 6.0).abs() < 0.05, "block rests on the platform: {b0:?}");
        // Slide it (+8 in y, its limit) over the chasm cell (8, 16); it drops 4 to the floor.
        e.set_block_xy(0, 8.0, 16.0);
        for _ in 0..30 {
            e.step(&[0.0; 8], &mut o);
        }
        let b1 = e.blocks()[0];
        println!("block at {b1:?}");
        assert!((b1[2] - 2.0).abs() < 0.05, "block should lie on the floor, top flush with z = 4: {b1:?}");
        assert!((b1[1] - 16.0).abs() < 0.1 && (b1[0] - 8.0).abs() < 1e-3, "{b1:?}");
    }

    #[test]
    fn observation_dims_match_the_reference() {
        let d = |e: AntMaze| e.spec().obs_dim();
        assert_eq!(d(ant::<MazeL>(false)), 30);
        assert_eq!(d(ant::<MazeReflectedL>(false)), 30);
        assert_eq!(d(ant::<PushL>(false)), 30);
        assert_eq!(d(ant::<FallL>(false)), 30);
        assert_eq!(d(ant::<BlockL>(false)), 33);
        assert_eq!(d(ant::<BlockMazeL>(false)), 33);
        assert_eq!(d(ant::<MazeL>(true)), 105);
        assert_eq!(d(ant::<PushL>(true)), 105);
        assert_eq!(d(ant::<FallL>(true)), 105);
        let e = ant::<BlockL>(false);
        let s = e.spec();
        assert_eq!(s.task.goal_indices, vec![3, 4]);
        assert_eq!(&s.obs.names[3..6], &["block_x", "block_y", "block_z"]);
        let mut o = vec![0.0; 33];
        e.observe(&mut o);
        // The spin block starts at (2, 0, 0.2) (reference §6).
        assert!(
            (o[3] - 2.0).abs() < 1e-5 && o[4].abs() < 1e-5 && (o[5] - 0.2).abs() < 1e-5,
            "{:?}",
            &o[3..6]
        );
        assert_eq!(s.action.low, vec![-30.0; 8]);
        let img = ant::<MazeL>(true);
        assert_eq!(img.spec().obs.mask[..3], [0.0, 0.0, 1.0]);
        assert!(img.spec().task.relative_goal);
        assert_eq!(ant::<FallL>(false).spec().task.eval_goals, vec![vec![0.0, 27.0, 4.5]]);
        assert_eq!(ant::<FallL>(true).spec().task.eval_goals, vec![vec![0.0, 27.0, 0.0]]);
    }

    /// The paper's headline goal per task (Experimental Details), and the ∩ maze's evaluation
    /// goals are the ⊃ maze's mirrored in x = y, its corridor running the other way.
    #[test]
    fn headline_goals_are_the_papers() {
        let h = |e: &dyn Env| e.spec().task.headline().unwrap().to_vec();
        assert_eq!(h(&ant::<MazeL>(false)), vec![0.0, 16.0]);
        assert_eq!(h(&ant::<MazeL>(true)), vec![0.0, 16.0]);
        assert_eq!(h(&ant::<MazeReflectedL>(false)), vec![16.0, 0.0]);
        assert_eq!(h(&ant::<PushL>(false)), vec![0.0, 19.0]);
        assert_eq!(h(&ant::<FallL>(false)), vec![0.0, 27.0, 4.5]);
        assert_eq!(h(&ant::<BlockL>(false)), vec![16.0, 16.0]);
        assert_eq!(h(&ant::<BlockMazeL>(false)), vec![0.0, 16.0]);
        let (m, r) = (ant::<MazeL>(false), ant::<MazeReflectedL>(false));
        let mirrored: Vec<Vec<f32>> = m.spec().task.eval_goals.iter().map(|g| vec![g[1], g[0]]).collect();
        let mut want = r.spec().task.eval_goals.clone();
        want.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let mut got = mirrored;
        got.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(got, want);
        // The headline is where the corridor ends: the free cell farthest from the start.
        let far = |e: &dyn Env| {
            let map = e.spec().map.clone().unwrap();
            let (start, goal) = (map.cell_of(0.0, 0.0).unwrap(), map.cell_of(h(e)[0], h(e)[1]).unwrap());
            let mut dist = vec![usize::MAX; map.rows * map.cols];
            let mut queue = std::collections::VecDeque::from([(start, 0)]);
            while let Some(((r, c), d)) = queue.pop_front() {
                if map.is_blocked(r, c) || dist[r * map.cols + c] != usize::MAX {
                    continue;
                }
                dist[r * map.cols + c] = d;
                for (dr, dc) in [(0i64, 1i64), (0, -1), (1, 0), (-1, 0)] {
                    let (nr, nc) = (r as i64 + dr, c as i64 + dc);
                    if nr >= 0 && nc >= 0 && (nr as usize) < map.rows && (nc as usize) < map.cols {
                        queue.push_back(((nr as usize, nc as usize), d + 1));
                    }
                }
            }
            let farthest = dist.iter().filter(|d| **d != usize::MAX).max().unwrap();
            assert_eq!(
                dist[goal.0 * map.cols + goal.1],
                *farthest,
                "{}: the headline ends the corridor",
                e.spec().name
            );
        };
        far(&m);
        far(&r);
    }

    #[test]
    fn same_seed_same_run_and_state_round_trip() {
        let run = |seed: u64, save_at: Option<usize>| {
            let mut e = ant::<PushL>(false);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut o = vec![0.0; 30];
            e.reset(&mut rng, &mut o);
            let mut saved = None;
            for t in 0..80 {
                if Some(t) == save_at {
                    saved = Some(e.save_state());
                }
                let a: Vec<f32> = (0..8).map(|_| rng.gen_range(-30.0..30.0)).collect();
                e.step(&a, &mut o);
            }
            (o, saved, rng)
        };
        let (a, _, _) = run(5, None);
        let (b, saved, _) = run(5, Some(40));
        assert_eq!(a, b);
        let (c, _, _) = run(6, None);
        assert_ne!(a, c);
        // Replay steps 40..80 from the snapshot with the same actions.
        let mut e = ant::<PushL>(false);
        e.load_state(&saved.unwrap()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut o = vec![0.0; 30];
        let mut scratch = ant::<PushL>(false);
        scratch.reset(&mut rng, &mut o);
        for t in 0..80 {
            let a: Vec<f32> = (0..8).map(|_| rng.gen_range(-30.0..30.0)).collect();
            if t >= 40 {
                e.step(&a, &mut o);
            }
        }
        assert_eq!(o, a, "a restored snapshot continues bit for bit");
        assert!(ant::<MazeL>(false).load_state(b"junk").is_err());
    }

    /// The view of ant_maze from (16, 0), derived from the grid by hand: pixel (k, l) shows cell
    /// (1 + k − 2, 3 + l − 2). The reference's truncation also drops the column three cells to the
    /// left (x = −8, grid column 0) onto view column 0.
    #[test]
    fn top_down_view_matches_hand_computed_pixels() {
        for mode in [ViewMode::Exact, ViewMode::Reference] {
            let mut e =
                AntMaze::new(AntConfig::<MazeL> { images: true, view: mode, ..Default::default() }).unwrap();
            e.set_xy(16.0, 0.0);
            let mut o = vec![0.0; 105];
            e.observe(&mut o);
            let g = e.maze.grid.clone();
            let wall = |i: i64, j: i64| {
                (0..5).contains(&i) && (0..5).contains(&j) && g[i as usize][j as usize] == Cell::Wall
            };
            for k in 0..5i64 {
                for l in 0..5i64 {
                    let mut want = wall(1 + k - 2, 3 + l - 2) as i32 as f32;
                    if mode == ViewMode::Reference && l == 0 {
                        want += wall(1 + k - 2, 0) as i32 as f32;
                    }
                    let got = o[29 + ((k * 5 + l) * 3) as usize];
                    assert!((got - want).abs() < 1e-4, "{mode:?} pixel ({k},{l}): {got} vs {want}");
                    for ch in 1..3 {
                        assert_eq!(o[29 + ((k * 5 + l) * 3 + ch) as usize], 0.0);
                    }
                }
            }
        }
        // Push: the block (0, 8) seen from the start is one cell up: pixel (3, 2), channel 2
        // (reference order) or 1 (paper order).
        for (order, ch) in [(ChannelOrder::Reference, 2), (ChannelOrder::Paper, 1)] {
            let mut e =
                AntMaze::new(AntConfig::<PushL> { images: true, channels: order, ..Default::default() })
                    .unwrap();
            e.set_xy(0.0, 0.0);
            let mut o = vec![0.0; 105];
            e.observe(&mut o);
            assert!((o[29 + (3 * 5 + 2) * 3 + ch] - 1.0).abs() < 1e-5);
            assert_eq!(o[29..104].iter().skip(ch).step_by(3).sum::<f32>(), 1.0);
        }
        // Fall: the chasm cells (0, 16), (8, 16) from the start: pixels (4, 2), (4, 3), chasm channel.
        let mut e = ant::<FallL>(true);
        e.set_xy(0.0, 0.0);
        let mut o = vec![0.0; 105];
        e.observe(&mut o);
        assert_eq!(o[29 + (4 * 5 + 2) * 3 + 1], 1.0);
        assert_eq!(o[29 + (4 * 5 + 3) * 3 + 1], 1.0);
    }
}
#[cfg(test)]
mod noise_probe {
    use super::*;

    /// Mean ‖Δ(x, y)‖ of the ant from its settled init pose under clip(N(0, sd²), ±30) torques,
    /// after 10 and 100 steps, over `trials` trials (benches/noise_probe_mujoco.py does the same
    /// in MuJoCo).
    fn probe(sd: f32, trials: usize, rng: &mut goalspace_core::Rng) -> (f64, f64) {
        let (mut d10, mut d100) = (0.0, 0.0);
        for _ in 0..trials {
            let mut e = AntMaze::new(AntConfig::<MazeL>::default()).unwrap();
            let mut o = vec![0.0; 30];
            e.observe(&mut o);
            for _ in 0..10 {
                e.step(&[0.0; 8], &mut o);
            }
            let (x0, y0) = (o[0], o[1]);
            let dist =
                |o: &[f32]| (((o[0] - x0).powi(2) + (o[1] - y0).powi(2)) as f64).sqrt() / trials as f64;
            for t in 0..100 {
                let a: Vec<f32> =
                    (0..8).map(|_| (sd * goalspace_core::normal(rng)).clamp(-30.0, 30.0)).collect();
                e.step(&a, &mut o);
                if t == 9 {
                    d10 += dist(&o);
                }
            }
            d100 += dist(&o);
        }
        (d10, d100)
    }

    /// The torso's height after `steps` zero-torque steps from the reset pose.
    fn settled_height(cfg: AntConfig<MazeL>, steps: usize) -> f32 {
        let mut e = AntMaze::new(cfg).unwrap();
        let mut o = vec![0.0; 30];
        for _ in 0..steps {
            e.step(&[0.0; 8], &mut o);
        }
        o[2]
    }

    /// `contact_hz` reaches rapier's solver: contacts at 1 Hz are so soft that the standing ant
    /// sinks (0.41 against 0.55 at rapier's default stiffness), at 30 Hz it stands as before.
    #[test]
    fn soft_contacts_let_the_ant_sink() {
        let soft =
            |hz: f32| AntConfig::<MazeL> { contact_hz: hz, contact_damping_ratio: 0.5, ..Default::default() };
        let (stiff, h30, h1) = (
            settled_height(AntConfig::default(), 30),
            settled_height(soft(30.0), 30),
            settled_height(soft(1.0), 30),
        );
        assert!((stiff - 0.55).abs() < 0.02 && (h30 - stiff).abs() < 0.01, "{stiff} {h30}");
        assert!(h1 < stiff - 0.08, "1 Hz contacts: {h1} against {stiff}");
    }

    /// How far action noise moves the rapier ant against MuJoCo's on the same model
    /// (benches/noise_probe_mujoco.json: MuJoCo 4.0.1, Ant Maze's contact settings, 5 × 20 trials).
    /// Over one meta period (10 steps), the window the low level learns from, the two agree
    /// within 35 % at every std; over 100 steps too for sd ≥ 3. At sd = 1 (the reference's
    /// low-level exploration) rapier's ant drifts 2–4× further over 100 steps than MuJoCo's with
    /// Ant Maze's solimp (0.8) — about as far as MuJoCo's with the block tasks' stiffer solimp
    /// (0.995): DIFFERENCES.md. That difference is asserted too, so a change to it shows.
    #[test]
    fn noise_moves_the_ant_as_far_as_in_mujoco() {
        use rand::SeedableRng;
        // (sd, MuJoCo after 10, MuJoCo after 100): benches/noise_probe_mujoco.json.
        const MUJOCO: [(f32, f64, f64); 3] =
            [(1.0, 0.0342, 0.075), (3.0, 0.1158, 0.250), (10.0, 0.1762, 0.589)];
        let mut rng = goalspace_core::Rng::seed_from_u64(0);
        let (z10, z100) = probe(0.0, 2, &mut rng);
        assert!(z10 < 0.005 && z100 < 0.05, "without torques the settled ant stays put: {z10} {z100}");
        for (sd, m10, m100) in MUJOCO {
            let (r10, r100) = probe(sd, 40, &mut rng);
            println!("sd {sd}: rapier {r10:.4} / {r100:.3}, MuJoCo {m10:.4} / {m100:.3}");
            assert!((r10 - m10).abs() <= 0.35 * m10, "sd {sd}, 10 steps: rapier {r10} vs MuJoCo {m10}");
            if sd >= 3.0 {
                assert!(
                    (r100 - m100).abs() <= 0.35 * m100,
                    "sd {sd}, 100 steps: rapier {r100} vs MuJoCo {m100}"
                );
            } else {
                assert!(
                    (1.5 * m100..=5.0 * m100).contains(&r100),
                    "sd {sd}, 100 steps: rapier {r100} vs MuJoCo {m100}"
                );
            }
        }
    }
}
