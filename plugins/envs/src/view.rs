//! The 5×5×3 top-down view of the Images variants (reference §1.4).

use serde::{Deserialize, Serialize};

/// View side in pixels; each pixel is one maze cell (S × S world units).
pub const SIDE: usize = 5;
/// Flattened length: 5 × 5 × 3.
pub const LEN: usize = SIDE * SIDE * 3;

/// How an object's square is spread over the pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ViewMode {
    /// The reference's arithmetic: integer part by truncation toward zero, fraction by floor, so
    /// objects more than 2.5 cells below or left of the agent land on the wrong pixel.
    #[default]
    Reference,
    /// True area overlap of the object's S × S square with each pixel (floor for both).
    Exact,
}

/// Which channel each object class goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ChannelOrder {
    /// walls, chasms, movable blocks (the reference code).
    #[default]
    Reference,
    /// walls, movable blocks, chasms (the paper's text).
    Paper,
}

/// Object classes of the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    Wall,
    Chasm,
    Block,
}

impl ChannelOrder {
    pub fn channel(self, c: Class) -> usize {
        match (self, c) {
            (_, Class::Wall) => 0,
            (ChannelOrder::Reference, Class::Chasm) | (ChannelOrder::Paper, Class::Block) => 1,
            (ChannelOrder::Reference, Class::Block) | (ChannelOrder::Paper, Class::Chasm) => 2,
        }
    }
}

/// Add one object centred at world (x, y) to `view` (row, column, channel order; rows follow +y,
/// columns +x), for an agent at (ax, ay) and cell size `s` (reference §1.4 weights).
pub fn add_object(view: &mut [f32], mode: ViewMode, s: f32, agent: [f32; 2], obj: [f32; 2], ch: usize) {
    let ([ax, ay], [x, y]) = (agent, obj);
    let u = 2.0 + (y - ay + s / 2.0) / s;
    let v = 2.0 + (x - ax + s / 2.0) / s;
    let int = |z: f32| match mode {
        ViewMode::Reference => z.trunc(),
        ViewMode::Exact => z.floor(),
    };
    let (r0, c0) = (int(u) as i64, int(v) as i64);
    let (fr, fc) = (u - u.floor(), v - v.floor());
    let w = |f: f32| [(0.5 - f).max(0.0), 1.0 - (f - 0.5).abs(), (f - 0.5).max(0.0)];
    let (wr, wc) = (w(fr), w(fc));
    for (di, wri) in wr.iter().enumerate() {
        let r = r0 + di as i64 - 1;
        if !(0..SIDE as i64).contains(&r) || *wri == 0.0 {
            continue;
        }
        for (dj, wcj) in wc.iter().enumerate() {
            let c = c0 + dj as i64 - 1;
            if (0..SIDE as i64).contains(&c) {
                view[(r as usize * SIDE + c as usize) * 3 + ch] += wri * wcj;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(v: &[f32], r: usize, c: usize, ch: usize) -> f32 {
        v[(r * SIDE + c) * 3 + ch]
    }

    #[test]
    fn centred_object_fills_one_pixel() {
        let mut v = [0.0; LEN];
        add_object(&mut v, ViewMode::Reference, 8.0, [0.0, 0.0], [0.0, 0.0], 0);
        assert_eq!(px(&v, 2, 2, 0), 1.0);
        assert_eq!(v.iter().sum::<f32>(), 1.0);
        // One cell to the right (+x) is column 3; one cell up (+y) is row 3.
        let mut v = [0.0; LEN];
        add_object(&mut v, ViewMode::Reference, 8.0, [0.0, 0.0], [8.0, 8.0], 2);
        assert_eq!(px(&v, 3, 3, 2), 1.0);
    }

    #[test]
    fn half_cell_offset_splits_between_two_pixels() {
        // An object 4 units (half a cell) right of the agent: u = 2.5, v = 3.0 → fc = 0, fr = .5.
        let mut v = [0.0; LEN];
        add_object(&mut v, ViewMode::Exact, 8.0, [0.0, 0.0], [4.0, 0.0], 1);
        // v = 2 + (4 + 4)/8 = 3.0, fc = 0: half on column 2, half on column 3 of row 2.
        assert!((px(&v, 2, 2, 1) - 0.5).abs() < 1e-6);
        assert!((px(&v, 2, 3, 1) - 0.5).abs() < 1e-6);
        // A quarter-cell offset in both axes: overlaps 0.75·0.75, 0.75·0.25, 0.25·0.75, 0.25·0.25.
        let mut v = [0.0; LEN];
        add_object(&mut v, ViewMode::Exact, 8.0, [0.0, 0.0], [2.0, 2.0], 0);
        assert!((px(&v, 2, 2, 0) - 0.5625).abs() < 1e-6);
        assert!((px(&v, 2, 3, 0) - 0.1875).abs() < 1e-6);
        assert!((px(&v, 3, 2, 0) - 0.1875).abs() < 1e-6);
        assert!((px(&v, 3, 3, 0) - 0.0625).abs() < 1e-6);
    }

    #[test]
    fn reference_truncation_quirk_differs_from_exact_far_left() {
        // An object 2.75 cells left of the agent: v = 2 + (−22 + 4)/8 = −0.25.
        // Exact: the square covers [−0.75, 0.25): 0.25 of it on column 0.
        let mut e = [0.0; LEN];
        add_object(&mut e, ViewMode::Exact, 8.0, [0.0, 0.0], [-22.0, 0.0], 0);
        assert!((px(&e, 2, 0, 0) - 0.25).abs() < 1e-6);
        assert!((e.iter().sum::<f32>() - 0.25).abs() < 1e-6);
        // Reference: c0 = trunc(−0.25) = 0, fc = 0.75 → w(0) = 0.75 on column 0, w(+1) = 0.25 on
        // column 1: the object shows up a whole cell too far right.
        let mut r = [0.0; LEN];
        add_object(&mut r, ViewMode::Reference, 8.0, [0.0, 0.0], [-22.0, 0.0], 0);
        assert!((px(&r, 2, 0, 0) - 0.75).abs() < 1e-6);
        assert!((px(&r, 2, 1, 0) - 0.25).abs() < 1e-6);
        // Right of the agent both modes agree.
        let (mut a, mut b) = ([0.0; LEN], [0.0; LEN]);
        add_object(&mut a, ViewMode::Exact, 8.0, [0.0, 0.0], [13.0, 3.0], 0);
        add_object(&mut b, ViewMode::Reference, 8.0, [0.0, 0.0], [13.0, 3.0], 0);
        assert_eq!(a, b);
    }

    #[test]
    fn channel_orders() {
        assert_eq!(ChannelOrder::Reference.channel(Class::Chasm), 1);
        assert_eq!(ChannelOrder::Reference.channel(Class::Block), 2);
        assert_eq!(ChannelOrder::Paper.channel(Class::Block), 1);
        assert_eq!(ChannelOrder::Paper.channel(Class::Chasm), 2);
    }
}
