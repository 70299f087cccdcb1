//! goalspace-envs: the worlds. Point Maze (kinematic) and the ant mazes on rapier3d share the
//! maze layouts of `maze` and the top-down view of `view`.

pub mod ant;
pub mod maze;
pub mod point;
pub mod view;

use goalspace_core::Registry;

/// Register every environment of this crate.
pub fn register(r: &mut Registry) {
    r.add_env::<point::PointMazeConfig>(
        "point_maze",
        "Point mass in the ⊃ maze (S = 4), kinematic steps, manual wall collision (reference §1.2)",
        |cfg| Ok(Box::new(point::PointMaze::new(cfg)?)),
    );
    use ant::{AntConfig, AntMaze};
    r.add_env::<AntConfig<ant::MazeL>>(
        "ant_maze",
        "Ant (rapier3d multibody) in the ⊃ maze, S = 8, goals x,y (reference §1.1, §1.3, §2)",
        |cfg| Ok(Box::new(AntMaze::new(cfg)?)),
    );
    r.add_env::<AntConfig<ant::MazeReflectedL>>(
        "ant_maze_reflected",
        "Ant maze turned from ⊃ to ∩ (the paper's transfer experiment)",
        |cfg| Ok(Box::new(AntMaze::new(cfg)?)),
    );
    r.add_env::<AntConfig<ant::PushL>>(
        "ant_push",
        "Ant Push: slide the XY block aside to reach (0, 19)",
        |cfg| Ok(Box::new(AntMaze::new(cfg)?)),
    );
    r.add_env::<AntConfig<ant::FallL>>(
        "ant_fall",
        "Ant Fall: raised maze, push the YZ block into the chasm to cross to (0, 27, 4.5)",
        |cfg| Ok(Box::new(AntMaze::new(cfg)?)),
    );
    r.add_env::<AntConfig<ant::BlockL>>(
        "ant_block",
        "Ant Block: push the small block to the target in a 3×3 room; goals are block x,y (33-D obs)",
        |cfg| Ok(Box::new(AntMaze::new(cfg)?)),
    );
    r.add_env::<AntConfig<ant::BlockMazeL>>(
        "ant_block_maze",
        "Ant Block Maze: push the small block along the ⊃ corridor; goals are block x,y",
        |cfg| Ok(Box::new(AntMaze::new(cfg)?)),
    );
}
