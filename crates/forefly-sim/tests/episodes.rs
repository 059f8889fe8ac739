//! Episodes of every split, the expert and the baselines closed loop, and
//! the cameras.

use forefly_metrics::{Evaluation, Group, Protocol, Split, Subset};
use forefly_sim::{
    Action, CameraConfig, Env, EnvConfig, ExpertPolicy, FixedPolicy, Policy, Purpose, RandomPolicy,
    Renderer, SemanticClass, SimEnv, View, find_episode, target_classes,
};
use nalgebra::Vector3;

fn episodes(
    split: Split,
    purpose: Purpose,
    n: usize,
    env: &mut SimEnv,
) -> Vec<forefly_sim::EpisodeSpec> {
    (0..n)
        .map(|k| {
            find_episode(split, purpose, k, |s, m| env.world_for(s, m))
                .expect("episode")
                .1
        })
        .collect()
}

#[test]
fn episodes_are_deterministic_and_respect_the_split_rules() {
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })
    .expect("valid");
    for split in Split::ALL {
        let a = episodes(split, Purpose::Eval, 4, &mut env);
        let b = episodes(split, Purpose::Eval, 4, &mut env);
        assert_eq!(a, b);
        for e in &a {
            assert!(
                target_classes(split).contains(&e.target.category),
                "{}",
                e.id
            );
            assert!(
                e.instruction.ends_with('.') && e.instruction.contains(&e.target.description),
                "{}",
                e.instruction
            );
            let last = e.gt_path.last().copied().expect("non-empty");
            assert!(
                (last - e.target.position).norm() < 20.0,
                "{}: gt ends {:.1} m away",
                e.id,
                (last - e.target.position).norm()
            );
        }
    }
    let train = episodes(Split::Seen, Purpose::Train, 3, &mut env);
    let eval = episodes(Split::Seen, Purpose::Eval, 3, &mut env);
    assert!(
        train
            .iter()
            .all(|t| eval.iter().all(|e| e.gt_path != t.gt_path))
    );
    assert!(!target_classes(Split::Seen).contains(&SemanticClass::Statue));
}

fn run(policy: &mut dyn Policy, split: Split, n: usize) -> (f64, f64) {
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })
    .expect("valid");
    let mut ev = Evaluation::new(Protocol::default()).expect("valid");
    for e in episodes(split, Purpose::Eval, n, &mut env) {
        let rec = forefly_sim::rollout(&mut env, policy, &e).expect("rollout");
        ev.add(&rec).expect("valid record");
    }
    let r = ev.report();
    (
        r.value(Group::All, Subset::Full, "sr").expect("n > 0"),
        r.value(Group::All, Subset::Full, "ne").expect("n > 0"),
    )
}

#[test]
fn expert_succeeds_and_baselines_do_not() {
    for split in Split::ALL {
        let (sr, ne) = run(&mut ExpertPolicy::new(), split, 8);
        assert!(sr >= 87.5, "{split}: expert SR {sr}");
        assert!(ne < 20.0, "{split}: expert NE {ne}");
        let (sr_random, _) = run(&mut RandomPolicy::new(1, 10.0), split, 8);
        assert!(sr_random <= 12.5, "{split}: random SR {sr_random}");
        let (sr_fixed, _) = run(&mut FixedPolicy::new(5.0), split, 8);
        assert!(sr_fixed <= 12.5, "{split}: fixed SR {sr_fixed}");
    }
}

#[test]
fn steps_end_on_stop_collision_and_time_limit() {
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        max_steps: 3,
        ..EnvConfig::default()
    })
    .expect("valid");
    let e = episodes(Split::Seen, Purpose::Eval, 1, &mut env).remove(0);
    env.reset(&e).expect("reset");
    let t = env.step(&Action::STOP).expect("step");
    assert!(t.done && t.info.stopped);
    assert!(
        env.step(&Action::STOP).is_err(),
        "stepping a finished episode is an error"
    );
    env.reset(&e).expect("reset");
    let up = Action {
        direction: Vector3::z(),
        magnitude_m: 1.0,
    };
    assert!(!env.step(&up).expect("step").done);
    assert!(!env.step(&up).expect("step").done);
    let t = env.step(&up).expect("step");
    assert!(t.done && t.info.timed_out && !t.info.stopped);
    // Flying down is clamped at the minimum altitude, not a crash.
    env.reset(&e).expect("reset");
    let down = Action {
        direction: -Vector3::z(),
        magnitude_m: 10.0,
    };
    let t = env.step(&down).expect("step");
    assert!(!t.info.collided && t.observation.pose.position.z == 2.0);
    // Flying at the nearest building collides, and the UAV stays put.
    let world = env.world(&e).expect("world");
    let start = e.start.position;
    let building = world
        .city
        .objects
        .iter()
        .filter(|o| o.class == SemanticClass::Building && o.top_m() > 10.0)
        .min_by(|a, b| {
            (a.centre.xy() - start.xy())
                .norm()
                .total_cmp(&(b.centre.xy() - start.xy()).norm())
        })
        .expect("a building");
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })
    .expect("valid");
    let mut obs = env.reset(&e).expect("reset");
    let mut collided = false;
    for _ in 0..100 {
        let to = building.centre - obs.pose.position;
        let body = obs.pose.world_to_body(&Vector3::new(to.x, to.y, 0.0));
        let before = env.path().len();
        let t = env
            .step(&Action::toward(body.normalize() * 5.0))
            .expect("step");
        if t.info.collided {
            assert!(t.done);
            assert_eq!(
                env.path().len(),
                before,
                "a collision does not move the UAV"
            );
            collided = true;
            break;
        }
        obs = t.observation;
    }
    assert!(collided);
    let rec = env.record().expect("record");
    assert!(rec.collided && !rec.stopped);
}

#[test]
fn five_views_have_sky_ground_and_objects() {
    let env = SimEnv::new(EnvConfig::default()).expect("valid");
    let mut env = env;
    let e = episodes(Split::Seen, Purpose::Eval, 1, &mut env).remove(0);
    let obs = env.reset(&e).expect("reset");
    let views = obs.views.expect("rendering on");
    let renderer = Renderer::new(CameraConfig::default()).expect("valid");
    assert_eq!(views.len(), View::ALL.len());
    for v in &views {
        assert_eq!((v.width, v.height), (48, 48));
        assert_eq!(v.rgb.len(), 3 * 48 * 48);
        assert!(v.depth_m.iter().all(|d| (0.0..=100.0).contains(d)));
    }
    // Some horizontal view sees sky in its top row, the down view sees none,
    // and buildings are in sight.
    let sky = SemanticClass::Sky as u8;
    assert!(views[..4].iter().any(|v| v.semantic[..48].contains(&sky)));
    assert!(
        views
            .iter()
            .any(|v| v.semantic.contains(&(SemanticClass::Building as u8)))
    );
    assert!(
        views[4]
            .semantic
            .iter()
            .all(|&c| c != SemanticClass::Sky as u8)
    );
    let _ = renderer;
    if let Ok(dir) = std::env::var("FOREFLY_DUMP_VIEWS") {
        for (v, name) in views.iter().zip(View::ALL) {
            v.write_png(&std::path::Path::new(&dir).join(format!("{}.png", name.as_str())))
                .expect("png");
        }
    }
}

#[test]
fn a_target_car_is_visible_from_40_m_at_the_default_resolution() {
    let world =
        forefly_sim::World::for_split(Split::Seen, 0, &forefly_sim::PlannerConfig::default())
            .expect("world");
    let renderer = Renderer::new(CameraConfig::default()).expect("valid");
    let mut checked = 0;
    for car in world
        .city
        .landmarks
        .iter()
        .filter(|l| l.class == SemanticClass::Car)
        .take(5)
    {
        // 40 m away at 10 m altitude, on whichever side has a clear line of sight.
        for k in 0..8 {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            let eye = car.position + Vector3::new(40.0 * a.cos(), 40.0 * a.sin(), 10.0);
            let to = car.position + Vector3::new(0.0, 0.0, 0.8) - eye;
            let hit = world.scene.cast_ray(&eye, &to.normalize(), 60.0);
            let clear = hit
                .and_then(|h| h.object)
                .is_some_and(|o| world.city.objects[o].landmark == Some(car.id));
            if !clear || world.scene.point_hits(&eye, 1.0) {
                continue;
            }
            let pose = forefly_sim::Pose {
                position: eye,
                yaw_rad: to.y.atan2(to.x),
            };
            let img = renderer.render(&world.city, &world.scene, &pose, View::Front);
            let pixels = img
                .semantic
                .iter()
                .filter(|&&c| c == SemanticClass::Car as u8)
                .count();
            assert!(
                pixels >= 2,
                "car {} seen by {pixels} pixels from 40 m",
                car.id
            );
            checked += 1;
            break;
        }
    }
    assert!(checked >= 2, "only {checked} cars had a clear view");
}

/// A learner's stop is learned over the training targets (cars, buses,
/// tents): at the lowest altitude the expert's routes end over them, 2 m
/// lower (a learner's stop varies by a metre or two), the UAV's sphere is
/// clear of the statues and kiosks of `unseen_object` too. At the old 8 m
/// hover a model that stopped where it had learned to descended into
/// statues up to 10.4 m tall.
#[test]
fn the_stop_learned_over_training_targets_clears_unseen_targets() {
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })
    .expect("valid");
    let radius = forefly_sim::UavConfig::default().radius_m;
    let learned = episodes(Split::Seen, Purpose::Train, 24, &mut env)
        .iter()
        .map(|e| e.gt_path.last().expect("non-empty").z)
        .fold(f64::INFINITY, f64::min);
    assert!(learned >= 14.0, "training routes end as low as {learned} m");
    for e in episodes(Split::UnseenObject, Purpose::Eval, 32, &mut env) {
        let last = e.gt_path.last().copied().expect("non-empty");
        let stop = nalgebra::Point3::new(last.x, last.y, learned - 2.0);
        let world = env
            .world_for(Split::UnseenObject, e.map_seed)
            .expect("world");
        assert!(
            !world.scene.sweep_hits(&last, &stop, radius),
            "{}: a stop at {:.1} m over the {} hits it",
            e.id,
            stop.z,
            e.target.description
        );
        assert!(
            (last - e.target.position).norm() <= 15.0,
            "{}: the goal is {:.1} m from the target",
            e.id,
            (last - e.target.position).norm()
        );
    }
}

/// The distractor world (issue 17): every episode's target is named
/// uniquely around it, has confusable distractors of both kinds in its
/// ring and one on the way from the start, the distractors are seen in the
/// semantic labels of the views along the route, and the expert still
/// succeeds on every episode.
#[test]
fn every_episode_has_distractors_and_the_expert_still_succeeds() {
    use forefly_sim::{confusable, in_distractor_ring, on_the_way, rollout, targetable};
    let mut env = SimEnv::new(EnvConfig {
        render: false,
        ..EnvConfig::default()
    })
    .expect("env");
    let renderer = Renderer::new(CameraConfig::default()).expect("valid");
    for split in Split::ALL {
        let mut seen_distractor = 0;
        for k in 0..12 {
            let (world, spec) =
                find_episode(split, Purpose::Eval, k, |s, m| env.world_for(s, m)).expect("episode");
            let city = &world.city;
            let target = &city.landmarks[spec.target.landmark];
            assert!(targetable(city, target), "{}", spec.id);
            assert!(
                spec.instruction.contains(&target.description()),
                "{}",
                spec.instruction
            );
            let way = on_the_way(city, target, spec.start.position.xy()).expect("on the way");
            assert!(confusable(target, way) && in_distractor_ring(target, way));
            // Over the distractor on the way, looking down, its class is in view.
            let above = forefly_sim::Pose {
                position: way.position + Vector3::new(0.0, 0.0, 30.0),
                yaw_rad: 0.0,
            };
            let down = renderer.render(city, &world.scene, &above, View::Down);
            let class = way.class as u8;
            seen_distractor += usize::from(down.semantic.contains(&class));
            let episode = rollout(&mut env, &mut ExpertPolicy::new(), &spec).expect("flies");
            let outcome = Protocol::default().evaluate(&episode).expect("valid");
            assert!(outcome.success, "{}: the expert failed", spec.id);
        }
        assert_eq!(seen_distractor, 12, "{split}");
    }
}
