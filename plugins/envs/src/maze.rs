//! Maze layouts (reference §1.3): grids, cell size, world coordinates, wall boxes. Shared by the
//! point and (later) the ant.

use serde::{Deserialize, Serialize};

/// How a movable block may move (reference §1.3 table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BlockKind {
    /// Slides in x and y (Push).
    XY,
    /// Slides in y and drops in z (Fall).
    YZ,
    /// The small block of Block tasks: slides in x, y and spins.
    SpinXY,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cell {
    Free,
    Wall,
    Start,
    Chasm,
    Movable(BlockKind),
}

/// The named layouts of the paper and the reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum MazeLayout {
    /// ⊃-shaped corridor (AntMaze / PointMaze).
    Maze,
    /// The same corridor turned to ∩ (the paper's transfer experiment; not in the reference).
    MazeReflected,
    Push,
    Fall,
    Block,
    BlockMaze,
}

impl MazeLayout {
    /// structure[i][j]: row i is world y, column j is world x (reference §1.3).
    pub fn grid(self) -> Vec<Vec<Cell>> {
        let rows: &[&str] = match self {
            MazeLayout::Maze => &["#####", "#R..#", "###.#", "#...#", "#####"],
            // The transpose of Maze: up the left side, across the top, down the right side.
            MazeLayout::MazeReflected => &["#####", "#R#.#", "#.#.#", "#...#", "#####"],
            MazeLayout::Push => &["#####", "#.R##", "#.P.#", "##.##", "#####"],
            MazeLayout::Fall => &["####", "#R.#", "#.F#", "#~~#", "#..#", "####"],
            MazeLayout::Block => &["#####", "#R..#", "#...#", "#...#", "#####"],
            MazeLayout::BlockMaze => &["####", "#R.#", "##.#", "#..#", "####"],
        };
        rows.iter()
            .map(|r| {
                r.chars()
                    .map(|c| match c {
                        '#' => Cell::Wall,
                        'R' => Cell::Start,
                        'P' => Cell::Movable(BlockKind::XY),
                        'F' => Cell::Movable(BlockKind::YZ),
                        '~' => Cell::Chasm,
                        _ => Cell::Free,
                    })
                    .collect()
            })
            .collect()
    }
}

/// An axis-aligned box: centre and half-extents.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    pub center: [f32; 3],
    pub half: [f32; 3],
}

/// A maze placed in the world: the start cell sits at the origin.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Maze {
    pub layout: MazeLayout,
    pub grid: Vec<Vec<Cell>>,
    /// Cell size S (ant 8, point 4).
    pub scale: f32,
    /// MAZE_HEIGHT h (walls are h·S tall).
    pub height: f32,
    pub start: (usize, usize),
}

impl Maze {
    pub fn new(layout: MazeLayout, scale: f32, height: f32) -> Self {
        let grid = layout.grid();
        let start = grid
            .iter()
            .enumerate()
            .find_map(|(i, r)| r.iter().position(|c| *c == Cell::Start).map(|j| (i, j)))
            .expect("every layout has one start cell");
        Self { layout, grid, scale, height, start }
    }
    pub fn rows(&self) -> usize {
        self.grid.len()
    }
    pub fn cols(&self) -> usize {
        self.grid[0].len()
    }
    /// World (x, y) of the centre of cell (i, j): x = j·S − j_r·S, y = i·S − i_r·S.
    pub fn cell_center(&self, i: usize, j: usize) -> (f32, f32) {
        let s = self.scale;
        ((j as f32 - self.start.1 as f32) * s, (i as f32 - self.start.0 as f32) * s)
    }
    /// Cells of one kind, in row-major order.
    pub fn cells(&self, pred: impl Fn(Cell) -> bool) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for (i, r) in self.grid.iter().enumerate() {
            for (j, c) in r.iter().enumerate() {
                if pred(*c) {
                    v.push((i, j));
                }
            }
        }
        v
    }
    /// Height offset h·S when the maze has a chasm (Fall), else 0 (reference §1.3 Elevation).
    pub fn height_offset(&self) -> f32 {
        if self.cells(|c| c == Cell::Chasm).is_empty() { 0.0 } else { self.height * self.scale }
    }
    /// Wall boxes: half-extent (S/2, S/2, h·S/2), centred at offset + h·S/2.
    pub fn wall_boxes(&self) -> Vec<Aabb> {
        let (s, h) = (self.scale, self.height);
        let z = self.height_offset() + h * s / 2.0;
        self.cells(|c| c == Cell::Wall)
            .into_iter()
            .map(|(i, j)| {
                let (x, y) = self.cell_center(i, j);
                Aabb { center: [x, y, z], half: [s / 2.0, s / 2.0, h * s / 2.0] }
            })
            .collect()
    }
    /// Whether (x, y) lies in the closed square of a wall cell (the point's manual collision,
    /// reference §1.2).
    pub fn in_wall(&self, x: f32, y: f32) -> bool {
        let hs = self.scale / 2.0;
        self.walls().any(|(i, j)| {
            let (cx, cy) = self.cell_center(i, j);
            (x - cx).abs() <= hs && (y - cy).abs() <= hs
        })
    }
    /// The wall cells in row-major order, without allocating (the point's every step asks).
    fn walls(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.grid.iter().enumerate().flat_map(|(i, r)| {
            r.iter().enumerate().filter(|(_, c)| **c == Cell::Wall).map(move |(j, _)| (i, j))
        })
    }
    /// The point's wall contact beyond the manual collision (`wall_push_out`, DIFFERENCES.md):
    /// (x, y) inside a wall cell's square by at most `depth` from one of its faces that borders a
    /// free cell is put just outside the nearest such face, as MuJoCo's contact pushes a sphere
    /// that a step has moved a little into a wall back out along the face; None where it lies
    /// deeper (the manual collision then undoes the step) or would land in another wall.
    pub fn push_out(&self, x: f32, y: f32, depth: f32) -> Option<(f32, f32)> {
        let hs = self.scale / 2.0;
        let (rows, cols) = (self.rows() as isize, self.cols() as isize);
        let free = |i: isize, j: isize| {
            (0..rows).contains(&i)
                && (0..cols).contains(&j)
                && self.grid[i as usize][j as usize] != Cell::Wall
        };
        let (mut px, mut py) = (x, y);
        for (i, j) in self.walls() {
            let (cx, cy) = self.cell_center(i, j);
            if (px - cx).abs() > hs || (py - cy).abs() > hs {
                continue;
            }
            let (i, j) = (i as isize, j as isize);
            // (borders a free cell, depth below the face, the point just outside it)
            let faces = [
                (free(i, j + 1), cx + hs - px, ((cx + hs).next_up(), py)),
                (free(i, j - 1), px - (cx - hs), ((cx - hs).next_down(), py)),
                (free(i + 1, j), cy + hs - py, (px, (cy + hs).next_up())),
                (free(i - 1, j), py - (cy - hs), (px, (cy - hs).next_down())),
            ];
            let nearest = faces.iter().filter(|f| f.0 && f.1 <= depth).min_by(|a, b| a.1.total_cmp(&b.1))?;
            (px, py) = nearest.2;
        }
        (!self.in_wall(px, py)).then_some((px, py))
    }
    /// The grid as the core contract describes it (walls block; chasms block the point too).
    pub fn grid_map(&self) -> goalspace_core::GridMap {
        let (x0, y0) = self.cell_center(0, 0);
        goalspace_core::GridMap {
            cell: self.scale,
            x0,
            y0,
            rows: self.rows(),
            cols: self.cols(),
            blocked: self.grid.iter().flatten().map(|c| matches!(c, Cell::Wall | Cell::Chasm)).collect(),
        }
    }
    /// World x,y extent of the whole grid (min_x, min_y, max_x, max_y).
    pub fn extent(&self) -> [f32; 4] {
        let (x0, y0) = self.cell_center(0, 0);
        let (x1, y1) = self.cell_center(self.rows() - 1, self.cols() - 1);
        let hs = self.scale / 2.0;
        [x0 - hs, y0 - hs, x1 + hs, y1 + hs]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ant_maze_free_cells_match_reference() {
        let m = Maze::new(MazeLayout::Maze, 8.0, 0.5);
        let free: Vec<_> = m
            .cells(|c| matches!(c, Cell::Free | Cell::Start))
            .into_iter()
            .map(|(i, j)| m.cell_center(i, j))
            .collect();
        for want in [(0.0, 0.0), (8.0, 0.0), (16.0, 0.0), (16.0, 8.0), (16.0, 16.0), (8.0, 16.0), (0.0, 16.0)]
        {
            assert!(free.contains(&want), "{want:?} not free");
        }
        assert_eq!(free.len(), 7);
        let w = m.wall_boxes();
        assert_eq!(w[0].half, [4.0, 4.0, 2.0]);
        assert_eq!(w[0].center[2], 2.0);
    }

    #[test]
    fn fall_is_elevated_and_push_block_sits_at_reference_cell() {
        let f = Maze::new(MazeLayout::Fall, 8.0, 0.5);
        assert_eq!(f.height_offset(), 4.0);
        let chasm: Vec<_> =
            f.cells(|c| c == Cell::Chasm).into_iter().map(|(i, j)| f.cell_center(i, j)).collect();
        assert_eq!(chasm, vec![(0.0, 16.0), (8.0, 16.0)]);
        let p = Maze::new(MazeLayout::Push, 8.0, 0.5);
        let b = p.cells(|c| matches!(c, Cell::Movable(_)));
        assert_eq!(p.cell_center(b[0].0, b[0].1), (0.0, 8.0));
    }

    #[test]
    fn reflected_maze_is_the_transpose() {
        let m = Maze::new(MazeLayout::Maze, 1.0, 0.5);
        let r = Maze::new(MazeLayout::MazeReflected, 1.0, 0.5);
        for i in 0..5 {
            for j in 0..5 {
                assert_eq!(m.grid[i][j], r.grid[j][i]);
            }
        }
    }
}
