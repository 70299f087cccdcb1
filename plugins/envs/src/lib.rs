//! goalspace-envs: the worlds. Point Maze today; the ant mazes build on the same maze layouts.

pub mod maze;
pub mod point;

use goalspace_core::Registry;

/// Register every environment of this crate.
pub fn register(r: &mut Registry) {
    r.add_env::<point::PointMazeConfig>(
        "point_maze",
        "Point mass in the ⊃ maze (S = 4), kinematic steps, manual wall collision (reference §1.2)",
        |cfg| Ok(Box::new(point::PointMaze::new(cfg)?)),
    );
}
