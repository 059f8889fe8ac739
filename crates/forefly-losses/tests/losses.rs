//! Exact values, detached targets, terminal samples and composition.

use burn::tensor::{Device, Tensor, TensorData};
use forefly_losses::{ActionLoss, DirectionLoss, LossBatch, LossTerm, Objective, WorldLoss};

fn t3(v: Vec<f32>, s: [usize; 3], d: &Device) -> Tensor<3> {
    Tensor::from_data(TensorData::new(v, s), d)
}
fn t2(v: Vec<f32>, s: [usize; 2], d: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, s), d)
}
fn t1(v: Vec<f32>, d: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), d)
}
fn scalar(t: Tensor<1>) -> f32 {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("f32")[0]
}

/// Two samples, N = 2 tokens of d = 2; the second sample is terminal.
fn batch(d: &Device) -> LossBatch {
    LossBatch {
        z_proximal: t3(vec![1.0, 2.0, 3.0, 4.0, 9.0, 9.0, 9.0, 9.0], [2, 2, 2], d),
        target_proximal: t3(vec![0.0, 2.0, 3.0, 2.0, 0.0, 0.0, 0.0, 0.0], [2, 2, 2], d),
        z_route: t3(vec![1.0; 8], [2, 2, 2], d),
        target_route: t3(vec![3.0; 8], [2, 2, 2], d),
        has_targets: t1(vec![1.0, 0.0], d),
        direction: t2(vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [2, 3], d),
        target_direction: t2(vec![0.0, 1.0, 0.0, 0.0, 1.0, 0.0], [2, 3], d),
        magnitude: t1(vec![5.0, 0.5], d),
        target_magnitude: t1(vec![3.0, 0.0], d),
        target_logit: Some(t1(vec![0.0, 2.0], d)),
        target_below: Some(t1(vec![1.0, 0.0], d)),
        // Two classes, two colours; sample 1's target is not known.
        class_logits: Some(t2(vec![0.0, 0.0, 5.0, -5.0], [2, 2], d)),
        colour_logits: Some(t2(vec![1.0, 1.0, 0.0, 0.0], [2, 2], d)),
        target_class: Some(t2(vec![1.0, 0.0, 0.0, 0.0], [2, 2], d)),
        target_colour: Some(t2(vec![0.0, 1.0, 0.0, 0.0], [2, 2], d)),
    }
}

#[test]
fn exact_values() {
    let d = Device::flex();
    let b = batch(&d);
    // Proximal: (1 + 0 + 0 + 4) / 4 = 1.25 for sample 0; route: 4; sample 1 ignored.
    assert_eq!(scalar(WorldLoss.forward(&b)), 1.25 + 4.0);
    // Action: sample 0: 1 - 0 + 2 = 3; sample 1: 1 - 1 + 0.5 = 0.5; mean 1.75.
    assert_eq!(scalar(ActionLoss.forward(&b)), 1.75);
    // Target probe: sample 0: softplus(0) - 0 = ln 2; sample 1:
    // softplus(2) - 0 = ln(1 + e^2); mean of the two.
    let want = (2f32.ln() + (1.0 + 2f32.exp()).ln()) / 2.0;
    assert!((scalar(forefly_losses::TargetBelowLoss.forward(&b)) - want).abs() < 1e-6);
    let none = LossBatch {
        target_logit: None,
        ..b.clone()
    };
    assert_eq!(scalar(forefly_losses::TargetBelowLoss.forward(&none)), 0.0);
    // Phrase: sample 0 alone is known: ln 2 (class, even logits) + ln 2
    // (colour, even logits); sample 1's confident logits count for nothing.
    let phrase = scalar(forefly_losses::PhraseLoss.forward(&b));
    assert!((phrase - 2.0 * 2f32.ln()).abs() < 1e-6, "{phrase}");
    let unlabelled = LossBatch {
        target_class: None,
        ..b.clone()
    };
    assert_eq!(scalar(forefly_losses::PhraseLoss.forward(&unlabelled)), 0.0);
    let (total, terms) = Objective::paper().forward(&b);
    assert_eq!(scalar(total), 5.25 + 1.75);
    assert_eq!(
        terms.iter().map(|t| t.name).collect::<Vec<_>>(),
        ["world", "action"]
    );
    let (total, _) = Objective::new()
        .with(0.5, WorldLoss)
        .with(2.0, ActionLoss)
        .forward(&b);
    assert_eq!(scalar(total), 0.5 * 5.25 + 2.0 * 1.75);
}

#[test]
fn the_direction_term_is_the_cosine_part_of_the_action_loss() {
    let d = Device::flex();
    let b = batch(&d);
    // Sample 0: 1 - 0 = 1; sample 1: 1 - 1 = 0; mean 0.5.
    assert_eq!(scalar(DirectionLoss.forward(&b)), 0.5);
    let (total, terms) = Objective::paper().with(4.0, DirectionLoss).forward(&b);
    assert_eq!(scalar(total), 5.25 + 1.75 + 4.0 * 0.5);
    assert_eq!(
        terms.iter().map(|t| t.name).collect::<Vec<_>>(),
        ["world", "action", "direction"]
    );
}

#[test]
fn targets_are_detached_and_predictions_get_gradient() {
    let d = Device::flex().autodiff();
    let mut b = batch(&d);
    b.z_proximal = b.z_proximal.require_grad();
    b.target_proximal = b.target_proximal.require_grad();
    let (total, _) = Objective::paper().forward(&b);
    let grads = total.backward();
    let g = b.z_proximal.grad(&grads).expect("prediction gradient");
    // d/dz of (z - t)^2 / 4 for sample 0 = (z - t) / 2; sample 1 is terminal: 0.
    let g: Vec<f32> = g.into_data().convert::<f32>().try_to_vec().expect("f32");
    assert_eq!(g, vec![0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(
        b.target_proximal
            .grad(&grads)
            .is_none_or(|g| g.abs().sum().into_scalar::<f32>() == 0.0),
        "no gradient reaches the target"
    );
}

/// Sample `i` of [`batch`] alone.
fn sample(b: &LossBatch, i: usize) -> LossBatch {
    let r = i..i + 1;
    LossBatch {
        z_proximal: b.z_proximal.clone().slice([r.clone()]),
        target_proximal: b.target_proximal.clone().slice([r.clone()]),
        z_route: b.z_route.clone().slice([r.clone()]),
        target_route: b.target_route.clone().slice([r.clone()]),
        has_targets: b.has_targets.clone().slice([r.clone()]),
        direction: b.direction.clone().slice([r.clone()]),
        target_direction: b.target_direction.clone().slice([r.clone()]),
        magnitude: b.magnitude.clone().slice([r.clone()]),
        target_magnitude: b.target_magnitude.clone().slice([r.clone()]),
        target_logit: b.target_logit.clone().map(|t| t.slice([r.clone()])),
        target_below: b.target_below.clone().map(|t| t.slice([r.clone()])),
        class_logits: b.class_logits.clone().map(|t| t.slice([r.clone()])),
        colour_logits: b.colour_logits.clone().map(|t| t.slice([r.clone()])),
        target_class: b.target_class.clone().map(|t| t.slice([r.clone()])),
        target_colour: b.target_colour.clone().map(|t| t.slice([r])),
    }
}

#[test]
fn parts_of_a_batch_add_up_to_the_whole() {
    use forefly_losses::BatchCounts;
    let d = Device::flex();
    let b = batch(&d);
    let whole = BatchCounts {
        samples: 2,
        with_targets: 1,
    };
    let objective = Objective::new().with(0.5, WorldLoss).with(2.0, ActionLoss);
    let (total, terms) = objective.forward(&b);
    // Sample 0 has targets, sample 1 is terminal (its world share is 0).
    let parts = [(0, 1), (1, 0)].map(|(i, with_targets)| {
        objective.forward_part(
            &sample(&b, i),
            BatchCounts {
                samples: 1,
                with_targets,
            },
            whole,
        )
    });
    let sum: f32 = parts.iter().map(|(t, _)| scalar(t.clone())).sum();
    assert_eq!(sum, scalar(total));
    for (k, term) in terms.iter().enumerate() {
        let parts: f32 = parts.iter().map(|(_, v)| scalar(v[k].value.clone())).sum();
        assert_eq!(parts, scalar(term.value.clone()), "{}", term.name);
    }
    // The whole batch as its own part is the batch.
    let (same, _) = objective.forward_part(&b, whole, whole);
    assert_eq!(scalar(same), scalar(objective.forward(&b).0));
}
