//! Replay buffers (reference §3.3–3.4): circular, fixed-width f32 rows, uniform sampling with
//! replacement over what has been added.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// A circular buffer of fixed-width rows.
#[derive(Clone, Serialize, Deserialize)]
pub struct RowBuffer {
    width: usize,
    capacity: usize,
    next: usize,
    len: usize,
    added: u64,
    data: Vec<f32>,
}

impl RowBuffer {
    pub fn new(width: usize, capacity: usize) -> Self {
        assert!(capacity > 0 && width > 0);
        Self { width, capacity, next: 0, len: 0, added: 0, data: Vec::new() }
    }
    pub fn width(&self) -> usize {
        self.width
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    /// Total rows ever pushed.
    pub fn added(&self) -> u64 {
        self.added
    }
    /// Slot the next row goes to; write it with `row_mut`, then `commit`.
    pub fn push_slot(&mut self) -> &mut [f32] {
        let need = (self.next + 1) * self.width;
        if self.data.len() < need {
            // Grows in chunks up to capacity: a 200k buffer costs memory only as it fills.
            let target = (need.max(self.data.len() * 2)).min(self.capacity * self.width);
            self.data.resize(target.max(need), 0.0);
        }
        let o = self.next * self.width;
        &mut self.data[o..o + self.width]
    }
    pub fn commit(&mut self) {
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.added += 1;
    }
    pub fn push(&mut self, row: &[f32]) {
        assert_eq!(row.len(), self.width);
        self.push_slot().copy_from_slice(row);
        self.commit();
    }
    pub fn row(&self, i: usize) -> &[f32] {
        assert!(i < self.len);
        &self.data[i * self.width..(i + 1) * self.width]
    }
    pub fn sample_index(&self, rng: &mut impl Rng) -> usize {
        rng.gen_range(0..self.len)
    }
}

/// Column layout of a packed row: named fields of fixed width, in order.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Layout {
    offsets: Vec<(usize, usize)>,
}

impl Layout {
    pub fn new(widths: &[usize]) -> Self {
        let mut o = 0;
        let offsets = widths
            .iter()
            .map(|w| {
                let r = (o, *w);
                o += w;
                r
            })
            .collect();
        Self { offsets }
    }
    pub fn width(&self) -> usize {
        self.offsets.last().map(|(o, w)| o + w).unwrap_or(0)
    }
    pub fn field<'a>(&self, row: &'a [f32], i: usize) -> &'a [f32] {
        let (o, w) = self.offsets[i];
        &row[o..o + w]
    }
    pub fn field_mut<'a>(&self, row: &'a mut [f32], i: usize) -> &'a mut [f32] {
        let (o, w) = self.offsets[i];
        &mut row[o..o + w]
    }
}

/// A batch of low-level transitions (s, a, r_env, s′, g, g′), reference §3.4. Row-major.
#[derive(Clone, Default, Debug)]
pub struct TransitionBatch {
    pub len: usize,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub goal: Vec<f32>,
    pub next_goal: Vec<f32>,
}

/// Low-level replay: one row per env step.
#[derive(Clone, Serialize, Deserialize)]
pub struct TransitionReplay {
    pub obs_dim: usize,
    pub action_dim: usize,
    pub goal_dim: usize,
    layout: Layout,
    buf: RowBuffer,
}

impl TransitionReplay {
    pub fn new(obs_dim: usize, action_dim: usize, goal_dim: usize, capacity: usize) -> Self {
        let layout = Layout::new(&[obs_dim, action_dim, obs_dim, goal_dim, goal_dim]);
        let buf = RowBuffer::new(layout.width(), capacity);
        Self { obs_dim, action_dim, goal_dim, layout, buf }
    }
    pub fn len(&self) -> usize {
        self.buf.len()
    }
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }
    pub fn push(&mut self, s: &[f32], a: &[f32], s2: &[f32], g: &[f32], g2: &[f32]) {
        let row = self.buf.push_slot();
        for (i, v) in [s, a, s2, g, g2].into_iter().enumerate() {
            self.layout.field_mut(row, i).copy_from_slice(v);
        }
        self.buf.commit();
    }
    pub fn sample(&self, n: usize, rng: &mut impl Rng, out: &mut TransitionBatch) {
        out.len = n;
        out.obs.clear();
        out.action.clear();
        out.next_obs.clear();
        out.goal.clear();
        out.next_goal.clear();
        for _ in 0..n {
            let row = self.buf.row(self.buf.sample_index(rng));
            out.obs.extend_from_slice(self.layout.field(row, 0));
            out.action.extend_from_slice(self.layout.field(row, 1));
            out.next_obs.extend_from_slice(self.layout.field(row, 2));
            out.goal.extend_from_slice(self.layout.field(row, 3));
            out.next_goal.extend_from_slice(self.layout.field(row, 4));
        }
    }
}

/// A batch of c-step segments (meta transitions, reference §3.4). Row-major; `states` and
/// `actions` hold c rows per segment: s_start … s_{start+c−1} and the actions taken in them.
#[derive(Clone, Default, Debug)]
pub struct SegmentBatch {
    pub len: usize,
    pub meta_period: usize,
    pub obs_dim: usize,
    pub action_dim: usize,
    pub start: Vec<f32>,
    pub goal: Vec<f32>,
    pub reward: Vec<f32>,
    pub end: Vec<f32>,
    pub states: Vec<f32>,
    pub actions: Vec<f32>,
    pub task_goal: Vec<f32>,
    pub next_task_goal: Vec<f32>,
}

impl SegmentBatch {
    /// The state k steps after the start of segment b (k = c is s_end), reference §4.
    pub fn state_at(&self, b: usize, k: usize) -> &[f32] {
        let d = self.obs_dim;
        if k == self.meta_period {
            &self.end[b * d..(b + 1) * d]
        } else {
            let o = (b * self.meta_period + k) * d;
            &self.states[o..o + d]
        }
    }
}

/// One segment as the agent builds it.
pub struct Segment<'a> {
    pub start: &'a [f32],
    pub goal: &'a [f32],
    pub reward: f32,
    pub end: &'a [f32],
    pub states: &'a [f32],
    pub actions: &'a [f32],
    pub task_goal: &'a [f32],
    pub next_task_goal: &'a [f32],
}

/// Meta-level replay: one row per complete c-step segment.
#[derive(Clone, Serialize, Deserialize)]
pub struct SegmentReplay {
    pub obs_dim: usize,
    pub action_dim: usize,
    pub goal_dim: usize,
    pub task_goal_dim: usize,
    pub meta_period: usize,
    layout: Layout,
    buf: RowBuffer,
}

impl SegmentReplay {
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        goal_dim: usize,
        task_goal_dim: usize,
        meta_period: usize,
        capacity: usize,
    ) -> Self {
        let c = meta_period;
        let layout = Layout::new(&[
            obs_dim,
            goal_dim,
            1,
            obs_dim,
            c * obs_dim,
            c * action_dim,
            task_goal_dim,
            task_goal_dim,
        ]);
        let buf = RowBuffer::new(layout.width(), capacity);
        Self { obs_dim, action_dim, goal_dim, task_goal_dim, meta_period, layout, buf }
    }
    pub fn len(&self) -> usize {
        self.buf.len()
    }
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }
    pub fn push(&mut self, s: &Segment) {
        let row = self.buf.push_slot();
        let fields: [&[f32]; 8] = [
            s.start,
            s.goal,
            std::slice::from_ref(&s.reward),
            s.end,
            s.states,
            s.actions,
            s.task_goal,
            s.next_task_goal,
        ];
        for (i, v) in fields.into_iter().enumerate() {
            self.layout.field_mut(row, i).copy_from_slice(v);
        }
        self.buf.commit();
    }
    pub fn sample(&self, n: usize, rng: &mut impl Rng, out: &mut SegmentBatch) {
        out.len = n;
        out.meta_period = self.meta_period;
        out.obs_dim = self.obs_dim;
        out.action_dim = self.action_dim;
        let outs = [
            &mut out.start,
            &mut out.goal,
            &mut out.reward,
            &mut out.end,
            &mut out.states,
            &mut out.actions,
            &mut out.task_goal,
            &mut out.next_task_goal,
        ];
        let mut outs = outs;
        for o in outs.iter_mut() {
            o.clear();
        }
        for _ in 0..n {
            let row = self.buf.row(self.buf.sample_index(rng));
            for (i, o) in outs.iter_mut().enumerate() {
                o.extend_from_slice(self.layout.field(row, i));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn circular_buffer_overwrites_oldest() {
        let mut b = RowBuffer::new(2, 3);
        for i in 0..5 {
            b.push(&[i as f32, -(i as f32)]);
        }
        assert_eq!(b.len(), 3);
        assert_eq!(b.added(), 5);
        // Slots 0,1 were overwritten by rows 3,4.
        assert_eq!(b.row(0), &[3.0, -3.0]);
        assert_eq!(b.row(1), &[4.0, -4.0]);
        assert_eq!(b.row(2), &[2.0, -2.0]);
    }

    #[test]
    fn segment_round_trip() {
        let mut r = SegmentReplay::new(2, 1, 2, 2, 3, 10);
        let states = [0.0, 0.1, 1.0, 1.1, 2.0, 2.1];
        r.push(&Segment {
            start: &[0.0, 0.1],
            goal: &[5.0, 6.0],
            reward: -1.5,
            end: &[3.0, 3.1],
            states: &states,
            actions: &[0.5, 0.6, 0.7],
            task_goal: &[8.0, 8.0],
            next_task_goal: &[8.0, 8.0],
        });
        let mut b = SegmentBatch::default();
        r.sample(2, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0), &mut b);
        assert_eq!(b.len, 2);
        assert_eq!(b.reward, vec![-1.5, -1.5]);
        assert_eq!(b.state_at(1, 2), &[2.0, 2.1]);
        assert_eq!(b.state_at(1, 3), &[3.0, 3.1]);
        assert_eq!(&b.actions[3..], &[0.5, 0.6, 0.7]);
    }
}
