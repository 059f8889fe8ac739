//! The depth reflex in the built-in city: its depth conventions are the
//! renderer's own, so a flight it guards never touches what it flies past.

use forefly_agent::{DepthReflex, ReflexConfig};
use forefly_sim::Action;
use nalgebra::Vector3;

/// Flying straight ahead at 10 m a step from the start (about 2 m up)
/// runs into the city; guarded by the reflex, the same flights never
/// touch it (the depth conventions are the renderer's own).
#[test]
fn in_the_city_the_guarded_flight_never_collides() {
    use forefly_metrics::Split;
    use forefly_sim::{Env, EnvConfig, Purpose, SimEnv, find_episode};
    let config = EnvConfig {
        max_steps: 60,
        ..EnvConfig::default()
    };
    let reflex = DepthReflex::new(ReflexConfig::default(), &config.camera, config.uav);
    let mut env = SimEnv::new(config).expect("env");
    let (mut plain, mut guarded) = (0, 0);
    for k in 0..12 {
        let (_, spec) = find_episode(Split::Seen, Purpose::Eval, k, |s, m| env.world_for(s, m))
            .expect("episode");
        for guard in [false, true] {
            let mut obs = env.reset(&spec).expect("reset");
            loop {
                let ahead = Action {
                    direction: Vector3::x(),
                    magnitude_m: 10.0,
                };
                let action = match (&obs.views, guard) {
                    (Some(v), true) => {
                        let depth: Vec<f32> =
                            v.iter().flat_map(|i| i.depth_m.iter().copied()).collect();
                        reflex.guard(&depth, ahead)
                    }
                    _ => ahead,
                };
                let t = env.step(&action).expect("step");
                if t.done {
                    let collided = t.info.collided;
                    if guard {
                        guarded += usize::from(collided);
                    } else {
                        plain += usize::from(collided);
                    }
                    break;
                }
                obs = t.observation;
            }
        }
    }
    assert!(plain >= 3, "{plain} of 12 plain flights collided");
    assert_eq!(guarded, 0);
}
