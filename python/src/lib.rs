//! `goalspace._native`: goalspace's environments for Python. One env (`Env`) and a vector of
//! them stepped on native threads (`VecEnv`), with the task around each (training goals drawn
//! from the task's box, the reward −distance, success by the task's rule, the episode's length),
//! as the training loop of `goalspace run` sees them (docs/reference.md §2). The gymnasium
//! classes in `goalspace/` wrap these.

use goalspace_core::{EnvSpec, Registry, Rng, rng_stream};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The random streams of one env, from its seed: reset noise and training goals.
const ENV_STREAM: u64 = 0;
const GOAL_STREAM: u64 = 1;

fn registry() -> Registry {
    let mut r = Registry::new();
    goalspace_envs::register(&mut r);
    r
}

fn build(name: &str, settings_json: &str) -> PyResult<Box<dyn goalspace_core::Env>> {
    let settings: serde_json::Value = serde_json::from_str(settings_json)
        .map_err(|e| PyValueError::new_err(format!("settings of {name} are not JSON: {e}")))?;
    let reg = registry();
    reg.build_env(name, settings).map_err(|e| {
        let names: Vec<&str> =
            reg.list().into_iter().filter(|(k, _, _)| *k == goalspace_core::Kind::Env).map(|(_, n, _)| n).collect();
        PyValueError::new_err(format!("{name}: {e} (envs: {})", names.join(", ")))
    })
}

/// One env with its task: what a gymnasium step needs, in native buffers.
struct Task {
    env: Box<dyn goalspace_core::Env>,
    spec: EnvSpec,
    env_rng: Rng,
    goal_rng: Rng,
    /// The raw observation (x, y kept: the task reward needs them).
    obs: Vec<f32>,
    /// The goal in the task's coordinates (absolute; Images goals made absolute at reset).
    goal: Vec<f32>,
    t: usize,
}

/// What one step gives: reward, distance, truncated.
struct Stepped {
    reward: f32,
    distance: f32,
    truncated: bool,
}

impl Task {
    fn new(name: &str, settings_json: &str) -> PyResult<Self> {
        let env = build(name, settings_json)?;
        let spec = env.spec().clone();
        Ok(Self {
            obs: vec![0.0; spec.obs_dim()],
            goal: vec![0.0; spec.task.goal_dim()],
            env,
            spec,
            env_rng: rng_stream(0, ENV_STREAM),
            goal_rng: rng_stream(0, GOAL_STREAM),
            t: 0,
        })
    }

    fn reseed(&mut self, seed: u64) {
        self.env_rng = rng_stream(seed, ENV_STREAM);
        self.goal_rng = rng_stream(seed, GOAL_STREAM);
    }

    /// A new episode toward `goal` (task coordinates; Images: relative to the start, as the
    /// task's box is), or a goal drawn from the task's training box.
    fn reset(&mut self, goal: Option<&[f32]>) -> PyResult<()> {
        self.env.reset(&mut self.env_rng, &mut self.obs);
        let gd = self.spec.task.goal_dim();
        let mut g = vec![0.0; gd];
        match goal {
            Some(v) if v.len() == gd => g.copy_from_slice(v),
            Some(v) => {
                return Err(PyValueError::new_err(format!(
                    "the goal has {} entries; {} takes {gd}",
                    v.len(),
                    self.spec.name
                )));
            }
            None => self.spec.task.train_goals.sample(&mut self.goal_rng, &mut g),
        }
        self.spec.task.absolute_goal(&g, &self.obs, &mut self.goal);
        self.t = 0;
        Ok(())
    }

    fn step(&mut self, action: &[f32]) -> Stepped {
        let mut a = action.to_vec();
        self.spec.action.clip(&mut a);
        let mut next = std::mem::take(&mut self.obs);
        self.env.step(&a, &mut next);
        self.obs = next;
        self.t += 1;
        let distance = self.spec.task.distance(&self.obs, &self.goal);
        Stepped { reward: -distance, distance, truncated: self.t >= self.spec.episode_len }
    }

    /// The observation as the agent sees it: the spec's mask applied (Images: x, y zeroed).
    fn observation(&self, out: &mut [f32]) {
        for ((o, v), m) in out.iter_mut().zip(&self.obs).zip(&self.spec.obs.mask) {
            *o = v * m;
        }
    }

    fn achieved(&self, out: &mut [f32]) {
        for (o, &i) in out.iter_mut().zip(&self.spec.task.goal_indices) {
            *o = self.obs[i];
        }
    }
}

/// One env: `reset(seed, goal)`, `step(action)`, the spec as JSON, the scene for drawing.
/// (`unsendable`: a world belongs to the Python thread that made it.)
#[pyclass(module = "goalspace._native", unsendable)]
struct Env {
    task: Task,
}

#[pymethods]
impl Env {
    /// `name` a registered env (`ant_maze`, …), `settings` its settings as a JSON object.
    #[new]
    #[pyo3(signature = (name, settings = "{}"))]
    fn new(name: &str, settings: &str) -> PyResult<Self> {
        Ok(Self { task: Task::new(name, settings)? })
    }

    /// The env's spec (observation names and mask, action box, task, episode length) as JSON.
    fn spec_json(&self) -> String {
        serde_json::to_string(&self.task.spec).unwrap_or_default()
    }

    /// A new episode; `seed` reseeds the reset noise and the goal draws. Returns
    /// (observation, achieved goal, desired goal).
    #[pyo3(signature = (seed = None, goal = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        goal: Option<Vec<f32>>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>)> {
        if let Some(s) = seed {
            self.task.reseed(s);
        }
        self.task.reset(goal.as_deref())?;
        Ok(self.views(py))
    }

    /// One step: (observation, achieved goal, desired goal, reward, distance, truncated).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<f32>>,
        f32,
        f32,
        bool,
    )> {
        let a = action.as_slice()?;
        if a.len() != self.task.spec.action_dim() {
            return Err(PyValueError::new_err(format!(
                "the action has {} entries; {} takes {}",
                a.len(),
                self.task.spec.name,
                self.task.spec.action_dim()
            )));
        }
        let s = self.task.step(a);
        let (o, ag, dg) = self.views(py);
        Ok((o, ag, dg, s.reward, s.distance, s.truncated))
    }

    /// Walls, chasms, blocks ([x0, y0, x1, y1] each) and the agent's x, y, as JSON; null where
    /// the world is not a maze.
    fn scene_json(&self) -> String {
        match self.task.env.scene() {
            Some(s) => {
                let r = |v: &[goalspace_core::Rect]| v.iter().map(|r| [r.x0, r.y0, r.x1, r.y1]).collect::<Vec<_>>();
                serde_json::json!({"walls": r(&s.walls), "chasms": r(&s.chasms), "blocks": r(&s.blocks), "agent": s.agent})
                    .to_string()
            }
            None => "null".into(),
        }
    }
}

impl Env {
    fn views<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let mut o = vec![0.0; self.task.spec.obs_dim()];
        self.task.observation(&mut o);
        let mut ag = vec![0.0; self.task.spec.task.goal_dim()];
        self.task.achieved(&mut ag);
        (PyArray1::from_vec(py, o), PyArray1::from_vec(py, ag), PyArray1::from_vec(py, self.task.goal.clone()))
    }
}

/// N envs stepped on native threads with the GIL released; every output is one array for the
/// batch, each env writing its own rows (no copy per env). Autoreset as gymnasium 1.x's default
/// (next step): the step after an episode's last resets that env, ignores its action and
/// returns its first observation with reward 0.
#[pyclass(module = "goalspace._native", unsendable)]
struct VecEnv {
    tasks: Vec<Task>,
    /// Each env's episode ended at the last step: the next step resets it.
    pending_reset: Vec<bool>,
    threads: usize,
}

type Batch<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>);

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (name, n, settings = "{}", threads = 0))]
    fn new(name: &str, n: usize, settings: &str, threads: usize) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err("a vector env needs n ≥ 1 envs"));
        }
        let tasks = (0..n).map(|_| Task::new(name, settings)).collect::<PyResult<Vec<_>>>()?;
        let threads = if threads == 0 {
            std::thread::available_parallelism().map(|t| t.get()).unwrap_or(1)
        } else {
            threads
        };
        Ok(Self { pending_reset: vec![false; n], tasks, threads: threads.min(n) })
    }

    fn spec_json(&self) -> String {
        serde_json::to_string(&self.tasks[0].spec).unwrap_or_default()
    }

    /// Every env reset; env i seeded with `seeds[i]` where given. Returns the batch's
    /// (observations, achieved goals, desired goals).
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seeds: Option<Vec<Option<u64>>>) -> PyResult<Batch<'py>> {
        if let Some(s) = &seeds
            && s.len() != self.tasks.len()
        {
            return Err(PyValueError::new_err(format!("{} seeds for {} envs", s.len(), self.tasks.len())));
        }
        for (i, t) in self.tasks.iter_mut().enumerate() {
            if let Some(Some(s)) = seeds.as_ref().map(|v| v[i]) {
                t.reseed(s);
            }
            t.reset(None)?;
        }
        self.pending_reset.fill(false);
        Ok(self.batch(py))
    }

    /// One step of every env: (observations, achieved goals, desired goals, rewards, distances,
    /// truncated, reset), `reset[i]` true where env i was reset by this step (autoreset).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let n = self.tasks.len();
        let ad = self.tasks[0].spec.action_dim();
        let shape = actions.shape();
        if shape != [n, ad] {
            return Err(PyValueError::new_err(format!("actions of shape {shape:?}; this vector env takes [{n}, {ad}]")));
        }
        let a = actions.as_slice()?.to_vec();
        let mut out = vec![(0.0f32, 0.0f32, false, false); n];
        let (tasks, pending, threads) = (&mut self.tasks, &mut self.pending_reset, self.threads);
        py.detach(|| {
            let chunk = n.div_ceil(threads);
            let work = |tasks: &mut [Task], pending: &mut [bool], acts: &[f32], out: &mut [(f32, f32, bool, bool)]| {
                for (((t, p), a), o) in tasks.iter_mut().zip(pending.iter_mut()).zip(acts.chunks(ad)).zip(out.iter_mut()) {
                    if *p {
                        // Autoreset (next step): a goal from the training box, reward 0.
                        let _ = t.reset(None);
                        *p = false;
                        let d = t.spec.task.distance(&t.obs, &t.goal);
                        *o = (0.0, d, false, true);
                    } else {
                        let s = t.step(a);
                        *p = s.truncated;
                        *o = (s.reward, s.distance, s.truncated, false);
                    }
                }
            };
            std::thread::scope(|sc| {
                let mut rest_t = &mut tasks[..];
                let mut rest_p = &mut pending[..];
                let mut rest_o = &mut out[..];
                let mut rest_a = &a[..];
                let mut handles = Vec::new();
                while !rest_t.is_empty() {
                    let k = chunk.min(rest_t.len());
                    let (t0, t1) = rest_t.split_at_mut(k);
                    let (p0, p1) = rest_p.split_at_mut(k);
                    let (o0, o1) = rest_o.split_at_mut(k);
                    let (a0, a1) = rest_a.split_at(k * ad);
                    (rest_t, rest_p, rest_o, rest_a) = (t1, p1, o1, a1);
                    if rest_t.is_empty() {
                        work(t0, p0, a0, o0); // the last chunk on this thread
                    } else {
                        handles.push(sc.spawn(move || work(t0, p0, a0, o0)));
                    }
                }
                for h in handles {
                    h.join().expect("an env thread panicked");
                }
            });
        });
        let (o, ag, dg) = self.batch(py);
        Ok((
            o,
            ag,
            dg,
            PyArray1::from_iter(py, out.iter().map(|x| x.0)),
            PyArray1::from_iter(py, out.iter().map(|x| x.1)),
            PyArray1::from_iter(py, out.iter().map(|x| x.2)),
            PyArray1::from_iter(py, out.iter().map(|x| x.3)),
        ))
    }
}

impl VecEnv {
    fn batch<'py>(&self, py: Python<'py>) -> Batch<'py> {
        let n = self.tasks.len();
        let (od, gd) = (self.tasks[0].spec.obs_dim(), self.tasks[0].spec.task.goal_dim());
        let o = PyArray2::<f32>::zeros(py, [n, od], false);
        let ag = PyArray2::<f32>::zeros(py, [n, gd], false);
        let dg = PyArray2::<f32>::zeros(py, [n, gd], false);
        {
            // SAFETY: the arrays were just created here and no Python code has seen them.
            let (os, ags, dgs) =
                unsafe { (o.as_slice_mut().unwrap(), ag.as_slice_mut().unwrap(), dg.as_slice_mut().unwrap()) };
            for (i, t) in self.tasks.iter().enumerate() {
                t.observation(&mut os[i * od..(i + 1) * od]);
                t.achieved(&mut ags[i * gd..(i + 1) * gd]);
                dgs[i * gd..(i + 1) * gd].copy_from_slice(&t.goal);
            }
        }
        (o, ag, dg)
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add("ENVS", registry().list().into_iter().filter(|(k, _, _)| *k == goalspace_core::Kind::Env).map(|(_, n, _)| n).collect::<Vec<_>>())?;
    Ok(())
}
