//! ForeFly flying closed loop in the built-in world, many episodes in
//! lockstep so every step is one batched forward: each observation's five
//! views are encoded by `ψ`, the online dual memory (Algorithm 1) is updated
//! with the new position, and the model reads exactly what a training batch
//! holds ([`make_batch`] on the states so far), so training and flying cannot
//! drift apart. The visited states are kept, for DAgger and for plots.

use std::time::Instant;

use burn::tensor::Device;
use forefly_data::{PoseRecord, Sample, SampleConfig, VIEWS};
use forefly_memory::DualMemory;
use forefly_metrics::Episode;
use forefly_model::{ForeFly, InstructionTokenizer};
use forefly_sim::{Action, Env, EnvConfig, EpisodeSpec, SimEnv};
use nalgebra::Vector3;

use crate::batch::{BatchShape, EpisodeView, make_batch};
use crate::clearance::ClearanceSensor;
use crate::encode::encode_views;
use crate::error::{AgentError, Result, host};
use crate::features::EpisodeFeatures;
use crate::inputs::Views;
use crate::pools::{scoped_parts, thread_pools};
use crate::reflex::{DepthReflex, Reflex, ReflexConfig};
use crate::running::{Running, memory_error, missing_features};

/// One closed-loop episode of the model.
#[derive(Debug, Clone)]
pub struct Rollout {
    /// The `bench-metrics` record.
    pub episode: Episode,
    /// The episode.
    pub spec: EpisodeSpec,
    /// Instruction tokens.
    pub tokens: Vec<u32>,
    /// The states the policy acted in (the final pose of a stop or a
    /// collision included, the pose after the last timed-out step not).
    pub poses: Vec<PoseRecord>,
    /// `ψ` of the views of each of those states.
    pub features: EpisodeFeatures,
}

/// How closed-loop flights run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightConfig {
    /// The world's settings (views are always rendered: the model reads them).
    pub env: EnvConfig,
    /// The batch contract of the network flown ([`BatchShape::for_model`]).
    pub shape: BatchShape,
    /// Memory and anchor settings of the samples the model reads.
    pub sample: SampleConfig,
    /// Episodes flown at once, one batched forward per step.
    pub lockstep: usize,
    /// Threads stepping the running episodes' worlds (kinematics, collision
    /// sweep, the five views) between two forwards, each a contiguous part
    /// of them (1 to 16), and, above 1, parts the batched forward is split
    /// into, each on its own thread and rayon pool (the cores shared out).
    /// A given count is reproducible; across counts the flights agree up to
    /// the float rounding of the split forward (a part pads to its own
    /// longest instruction, masked either way), which a closed loop can
    /// carry on.
    pub threads: usize,
    /// The views the model is given ([`Views::Blank`]: an input ablation).
    pub views: Views,
    /// Whether the depth reflex guards the model's actions ([`Reflex`]; off
    /// with blank views, which carry no depth).
    pub reflex: Reflex,
}

impl FlightConfig {
    /// The built-in world and samples, `model`'s batch shape, 32 episodes in
    /// lockstep, their worlds stepped on 2 threads (both cores of a 2-core
    /// CPU).
    pub fn for_model(model: &ForeFly) -> Result<Self> {
        Ok(Self {
            env: EnvConfig::default(),
            shape: BatchShape::for_model(model)?,
            sample: SampleConfig::default(),
            lockstep: 32,
            threads: 2,
            views: Views::Rendered,
            reflex: Reflex::None,
        })
    }
}

/// Where the wall time of closed-loop flights went, summed over their
/// steps (seconds).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlightTimes {
    /// Batched steps taken (one forward of the model each).
    pub steps: usize,
    /// The world: resets and steps (kinematics, collision checks, the five
    /// views rendered with depth) and reading each observation into the
    /// episode's memory.
    pub world_s: f64,
    /// `ψ` over the current views of every running episode.
    pub encode_s: f64,
    /// The samples, the batch, the model's forward and the read-back of its
    /// actions.
    pub policy_s: f64,
}

impl FlightTimes {
    /// All three parts.
    pub fn total_s(&self) -> f64 {
        self.world_s + self.encode_s + self.policy_s
    }
}

/// Flies `model` (on the plain `device`) on every episode of `specs`, at
/// most `config.lockstep` at a time; `on_done` is called after each finished
/// episode. Results are in the order of `specs`.
pub fn fly(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    config: &FlightConfig,
    device: &Device,
    on_done: impl FnMut(&Rollout),
) -> Result<Vec<Rollout>> {
    fly_timed(model, tokenizer, specs, config, device, on_done).map(|(r, _)| r)
}

/// [`fly`], also saying where its time went.
pub fn fly_timed(
    model: &ForeFly,
    tokenizer: &InstructionTokenizer,
    specs: &[EpisodeSpec],
    config: &FlightConfig,
    device: &Device,
    mut on_done: impl FnMut(&Rollout),
) -> Result<(Vec<Rollout>, FlightTimes)> {
    let mut times = FlightTimes::default();
    if let Some(trained_deg) = model.visual.detector_ray_fov_deg() {
        let rendered_deg = config.env.camera.down_fov_deg;
        if (trained_deg - rendered_deg).abs() > 1e-6 {
            return Err(AgentError::DownViewField {
                trained_deg,
                rendered_deg,
            });
        }
    }
    let FlightConfig {
        env,
        shape,
        sample,
        lockstep,
        threads,
        views: seen,
        reflex,
    } = *config;
    let reflex = (reflex == Reflex::Depth && seen == Views::Rendered)
        .then(|| DepthReflex::new(ReflexConfig::default(), &env.camera, env.uav));
    // Blank views need no rendering, and their `ψ` is one frame's, encoded
    // once for the whole flight.
    let env = EnvConfig {
        render: seen == Views::Rendered,
        ..env
    };
    let mut blank: Option<(Vec<f32>, Vec<f32>)> = None;
    let (w, h) = (env.camera.width, env.camera.height);
    // What the depth views measure of the free space around the UAV, for a
    // network that reads it (blank views: nothing seen, every direction free).
    let sensor = shape
        .clearance
        .then(|| ClearanceSensor::new(&env.camera, env.uav));
    let blank_clearance = match &sensor {
        Some(s) => s.measure(&vec![0u8; VIEWS.len() * w * h])?.to_vec(),
        None => Vec::new(),
    };
    let memory = forefly_memory::MemoryConfig {
        local_tokens: 0,
        ..sample.memory
    };
    let pools = if threads > 1 {
        thread_pools(threads.min(16))?
    } else {
        Vec::new().into()
    };
    let mut out: Vec<Option<Rollout>> = vec![None; specs.len()];
    let mut queue = specs.iter().enumerate();
    let mut running: Vec<Running> = Vec::new();
    loop {
        while running.len() < lockstep.max(1) {
            let Some((index, spec)) = queue.next() else {
                break;
            };
            let clock = Instant::now();
            let mut e = SimEnv::new(env)?;
            let obs = e.reset(spec)?;
            let mut r = Running {
                index,
                env: e,
                spec: spec.clone(),
                tokens: tokenizer.encode(&spec.instruction)?,
                memory: DualMemory::new(memory).map_err(|e| memory_error(&spec.id, e))?,
                positions: Vec::new(),
                yaws: Vec::new(),
                features: None,
                views: Vec::new(),
                depth: Vec::new(),
                depth_m: Vec::new(),
            };
            r.observe(&obs, seen)?;
            times.world_s += clock.elapsed().as_secs_f64();
            running.push(r);
        }
        if running.is_empty() {
            break;
        }
        // One forward of ψ over the current views of every running episode.
        let clock = Instant::now();
        let n = running.len();
        if seen == Views::Blank {
            let (values, pairs) = match &blank {
                Some(b) => b,
                None => blank.insert(blank_features(model, [h, w], device)?),
            };
            for r in running.iter_mut() {
                r.push_features(values, pairs, &blank_clearance)?;
            }
        } else {
            let bytes: Vec<u8> = running
                .iter()
                .flat_map(|r| r.views.iter().copied())
                .collect();
            let depth: Vec<u8> = running
                .iter()
                .flat_map(|r| r.depth.iter().copied())
                .collect();
            let (values, pairs) =
                encode_views(&model.visual, &bytes, Some(&depth), [n, h, w], device)?;
            let per = values.len() / n;
            let per_pairs = pairs.len() / n;
            for (j, (r, f)) in running.iter_mut().zip(values.chunks_exact(per)).enumerate() {
                let clearance = match &sensor {
                    Some(s) => s.measure(&r.depth)?.to_vec(),
                    None => Vec::new(),
                };
                r.push_features(f, &pairs[j * per_pairs..(j + 1) * per_pairs], &clearance)?;
            }
        }
        times.encode_s += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let samples: Vec<Sample> = running.iter().map(Running::sample).collect();
        let items = running
            .iter()
            .zip(&samples)
            .map(|(r, s)| Ok((r.view()?, s)))
            .collect::<Result<Vec<(EpisodeView<'_>, &Sample)>>>()?;
        let (dir, mag) = act(model, &items, shape, device, &pools)?;
        let mut still = Vec::with_capacity(n);
        // Directions come in the batch's frame; the kinematics take the body's.
        let body: Vec<[f64; 3]> = items
            .iter()
            .enumerate()
            .map(|(j, (e, s))| {
                let d = [dir[3 * j], dir[3 * j + 1], dir[3 * j + 2]].map(f64::from);
                shape.frame_to_body(e, s.t, d)
            })
            .collect();
        drop(items);
        times.policy_s += clock.elapsed().as_secs_f64();
        times.steps += 1;
        let clock = Instant::now();
        let actions: Vec<Action> = body
            .iter()
            .zip(&mag)
            .zip(&running)
            .map(|((&d, &m), r)| {
                let action = Action {
                    direction: Vector3::from(d),
                    magnitude_m: f64::from(m),
                };
                match &reflex {
                    Some(guard) => guard.guard(&r.depth_m, action),
                    None => action,
                }
            })
            .collect();
        let ended = step_worlds(&mut running, &actions, threads, seen)?;
        for (mut r, done) in running.drain(..).zip(ended) {
            if !done {
                still.push(r);
                continue;
            }
            let episode = r
                .env
                .record()
                .ok_or(forefly_sim::SimError::NotRunning { last_step: None })?;
            let features = r
                .features
                .take()
                .ok_or_else(|| missing_features(&r.spec.id))?;
            let done = Rollout {
                episode,
                poses: pose_records(&r.positions, &r.yaws),
                spec: r.spec,
                tokens: r.tokens,
                features,
            };
            on_done(&done);
            out[r.index] = Some(done);
        }
        times.world_s += clock.elapsed().as_secs_f64();
        running = still;
    }
    Ok((out.into_iter().flatten().collect(), times))
}

/// `ψ` of one observation of five blank views (black, depth 0) and its
/// detector scores: what [`Views::Blank`] gives every state.
fn blank_features(
    model: &ForeFly,
    [h, w]: [usize; 2],
    device: &Device,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let views = VIEWS.len();
    let rgb = vec![0u8; views * h * w * 3];
    let depth = vec![0u8; views * h * w];
    encode_views(&model.visual, &rgb, Some(&depth), [1, h, w], device)
}

/// The model's actions for `items`: directions (`3` values per item, in
/// the batch's frame) and magnitudes (metres). With several `pools` the
/// batch is split into that many contiguous parts, each forwarded on its
/// own scoped thread inside its own pool (burn's CPU kernels run on the
/// current rayon pool): one batched forward of the tiny network's small
/// ops keeps about one core busy, two halves keep two. An item's action
/// depends on its part only through float rounding: a part pads to its own
/// longest instruction and route memory (masked either way).
fn act(
    model: &ForeFly,
    items: &[(EpisodeView<'_>, &Sample)],
    shape: BatchShape,
    device: &Device,
    pools: &[rayon::ThreadPool],
) -> Result<(Vec<f32>, Vec<f32>)> {
    let one = |part: &[(EpisodeView<'_>, &Sample)]| -> Result<(Vec<f32>, Vec<f32>)> {
        let batch = make_batch(part, &model.trajectory, shape, device);
        let action = model.forward(batch.input).action;
        Ok((
            host(action.direction, "action directions")?,
            host(action.magnitude, "action magnitudes")?,
        ))
    };
    let per = items.len().div_ceil(pools.len().max(1)).max(1);
    if items.len() <= per {
        return one(items);
    }
    let parts = scoped_parts(
        items.chunks(per).zip(pools),
        "a closed-loop forward",
        |(part, pool)| pool.install(|| one(part)),
    )?;
    let (mut dir, mut mag) = (Vec::with_capacity(3 * items.len()), Vec::new());
    for (d, m) in parts {
        dir.extend(d);
        mag.extend(m);
    }
    Ok((dir, mag))
}

/// Steps each running episode's world with its action (observing the new
/// state unless the episode ended), `running` split into contiguous parts
/// over `threads` scoped threads; whether each episode ended, in order.
fn step_worlds(
    running: &mut [Running],
    actions: &[Action],
    threads: usize,
    seen: Views,
) -> Result<Vec<bool>> {
    let step = |part: &mut [Running], acts: &[Action]| -> Result<Vec<bool>> {
        part.iter_mut()
            .zip(acts)
            .map(|(r, a)| {
                let t = r.env.step(a)?;
                if !t.done {
                    r.observe(&t.observation, seen)?;
                }
                Ok(t.done)
            })
            .collect()
    };
    let per = running.len().div_ceil(threads.clamp(1, 16)).max(1);
    if running.len() <= per {
        return step(running, actions);
    }
    let parts = scoped_parts(
        running.chunks_mut(per).zip(actions.chunks(per)),
        "a closed-loop world step",
        |(part, acts)| step(part, acts),
    )?;
    let mut ended = Vec::with_capacity(running.len());
    for p in parts {
        ended.extend(p);
    }
    Ok(ended)
}

/// The pose records of a flight's states: `positions[k]` (metres) with
/// `yaws[k]` (radians), in order.
pub fn pose_records(positions: &[[f64; 3]], yaws: &[f64]) -> Vec<PoseRecord> {
    positions
        .iter()
        .zip(yaws)
        .map(|(&position, &yaw_rad)| PoseRecord { position, yaw_rad })
        .collect()
}
