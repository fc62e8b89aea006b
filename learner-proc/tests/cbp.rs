//! Continual backprop over a long stream: the replacement count follows ρ × mature units × steps, and
//! no unit younger than the maturity threshold is ever replaced.

mod support;

use common::config::Method;
use learner_proc::StreamLearner;
use nn::{Layout, Net};
use support::*;

#[test]
fn replacement_rate_and_maturity_over_100k_steps() {
    let (mut cfg, arch) = small(Method::AdaptiveObGdCbp, 8, 3, 32, 3, false);
    cfg.threads = 1;
    cfg.cbp.replacement_rate = 5e-4;
    cfg.cbp.maturity = 1000;
    let m = cfg.cbp.maturity as u64;
    let mut l = StreamLearner::new(&cfg, arch, 21).unwrap();
    let steps = 100_000;
    let stream = RandomStream::new(&arch, 2000, 200, 1.0, 1);
    // Independent bookkeeping of every unit's age, from the replacement reports alone.
    let layers = arch.hidden_layers;
    let mut ages = vec![vec![vec![0u64; arch.hidden]; layers]; 2];
    let mut expected = 0.0f64;
    let (mut replaced, mut mature_unit_steps) = (0u64, 0u64);
    for t in 0..steps {
        for net in &mut ages {
            for layer in net.iter_mut() {
                for a in layer.iter_mut() {
                    *a += 1;
                }
                let mature = layer.iter().filter(|&&a| a > m).count() as u64;
                mature_unit_steps += mature;
                expected += cfg.cbp.replacement_rate as f64 * mature as f64;
            }
        }
        let info = l.update(&stream.transition(t % 2000));
        let (ra, rc) = l.last_replacements();
        assert_eq!(info.actor.replacements as usize, ra.len());
        assert_eq!(info.critic.replacements as usize, rc.len());
        for (n, list) in [ra, rc].into_iter().enumerate() {
            for r in list {
                assert!(r.age > m, "unit {r:?} replaced at age {} ≤ maturity {m}", r.age);
                assert_eq!(r.age, ages[n][r.layer][r.unit], "reported age matches the bookkeeping");
                ages[n][r.layer][r.unit] = 0;
                replaced += 1;
            }
        }
    }
    // ρ × (mature units, averaged over the run) × steps.
    let mean_mature = mature_unit_steps as f64 / steps as f64;
    let literal = cfg.cbp.replacement_rate as f64 * mean_mature * steps as f64;
    println!("replaced {replaced}; ρ × mean mature units ({mean_mature:.1}) × steps = {literal:.0}");
    assert!((expected - literal).abs() < 1e-6 * literal);
    assert!(replaced > 1000, "{replaced}");
    assert!((replaced as f64 - expected).abs() <= 0.2 * expected, "{replaced} vs {expected}");
    // The CBP state agrees with the bookkeeping.
    for (n, st) in [l.actor_state().clone(), l.critic_state().clone()].iter().enumerate() {
        let cbp = st.cbp.as_ref().expect("CBP state");
        for (k, layer) in cbp.layers.iter().enumerate() {
            assert_eq!(layer.ages, ages[n][k]);
        }
    }
}

#[test]
fn a_replaced_unit_is_reinitialised_with_zero_bias_and_outgoing_weights() {
    use common::config::CbpUtility;
    use learner_proc::cbp::{Cbp, CbpParams};
    use nn::rng::{Role, rng_for};
    let (_, arch) = small(Method::AdaptiveObGdCbp, 5, 2, 16, 2, false);
    let layout = Layout::new(&arch, Net::Critic);
    let mut params: Vec<f32> = (0..layout.len).map(|i| ((i * 37 % 101) as f32 - 50.0) * 0.01).collect();
    let p = CbpParams { utility: CbpUtility::ActivityWeighted, replacement_rate: 0.1, maturity: 3, decay: 0.99 };
    let mut cbp = Cbp::new(p, &layout, rng_for(1, Role::Cbp, 0));
    // Unit 5 of hidden layer 1 gets the smallest utility: zero outgoing weights.
    let out = &layout.layers[2];
    for k in 0..out.fan_out {
        params[out.weight.start + k * out.fan_in + 5] = 0.0;
    }
    let before = params.clone();
    let mut list = Vec::new();
    let mut n = 0;
    for _ in 0..4 {
        n += cbp.replace(&layout, &mut params, &mut list);
    }
    // Age 4 > 3 on the 4th call: ρ·16 = 1.6 → one unit per layer.
    assert_eq!(n, 2, "{list:?}");
    let r = list.iter().find(|r| r.layer == 1).unwrap();
    assert_eq!((r.unit, r.age), (5, 4));
    let inl = &layout.layers[1];
    let bound = 5.0 / 3.0 * (3.0f32 / inl.fan_in as f32).sqrt();
    let row = &params[inl.weight.start + 5 * inl.fan_in..inl.weight.start + 6 * inl.fan_in];
    assert!(row.iter().all(|w| w.abs() <= bound) && row.iter().filter(|w| **w != 0.0).count() > inl.fan_in / 2);
    assert_ne!(row, &before[inl.weight.start + 5 * inl.fan_in..inl.weight.start + 6 * inl.fan_in]);
    assert_eq!(params[inl.bias.start + 5], 0.0);
    for k in 0..out.fan_out {
        assert_eq!(params[out.weight.start + k * out.fan_in + 5], 0.0);
    }
    assert_eq!(cbp.layers[1].ages[5], 0);
    // Nothing else changed in layer 1's rows, except the column of the unit replaced in layer 0
    // (its outgoing weights are layer 1's input column).
    let r0 = list.iter().find(|r| r.layer == 0).unwrap().unit;
    for u in (0..16).filter(|&u| u != 5) {
        for j in (0..inl.fan_in).filter(|&j| j != r0) {
            let i = inl.weight.start + u * inl.fan_in + j;
            assert_eq!(params[i], before[i], "row {u} col {j}");
        }
        assert_eq!(params[inl.weight.start + u * inl.fan_in + r0], 0.0);
    }
}

#[test]
fn the_utility_decides_whether_a_saturated_unit_or_a_weak_one_goes_first() {
    use common::config::CbpUtility;
    use learner_proc::cbp::{Cbp, CbpParams};
    use nn::rng::{Role, rng_for};
    let (_, arch) = small(Method::AdaptiveObGdCbp, 5, 2, 16, 2, false);
    let layout = Layout::new(&arch, Net::Critic);
    let mut params: Vec<f32> = (0..layout.len).map(|i| 0.2 + ((i * 37 % 101) as f32) * 0.001).collect();
    // In hidden layer 1, unit 3 has the weakest outgoing weights, unit 9 a saturated feature average.
    let out = &layout.layers[2];
    for k in 0..out.fan_out {
        params[out.weight.start + k * out.fan_in + 3] = 0.01;
    }
    let first_replaced = |utility| {
        let p = CbpParams { utility, replacement_rate: 0.1, maturity: 3, decay: 0.99 };
        let mut cbp = Cbp::new(p, &layout, rng_for(1, Role::Cbp, 0));
        cbp.layers[1].features[9] = 0.999;
        let (mut w, mut list) = (params.clone(), Vec::new());
        for _ in 0..4 {
            cbp.replace(&layout, &mut w, &mut list);
        }
        list.iter().find(|r| r.layer == 1).expect("one replacement in layer 1").unit
    };
    assert_eq!(first_replaced(CbpUtility::OutgoingWeights), 3);
    assert_eq!(first_replaced(CbpUtility::ActivityWeighted), 9);
}

/// The outgoing-weights utility ignores the feature average, so it makes the very updates the
/// activity-weighted one makes when the average is held at 0 (η = 1): the committed `decay1`
/// diagnostics are runs of today's default.
#[test]
fn outgoing_weights_is_activity_weighted_with_the_features_held_at_zero() {
    use common::config::CbpUtility;
    let run = |utility, decay| {
        let (mut cfg, arch) = small(Method::AdaptiveObGdCbp, 8, 3, 32, 3, false);
        (cfg.threads, cfg.cbp.utility, cfg.cbp.decay) = (1, utility, decay);
        (cfg.cbp.replacement_rate, cfg.cbp.maturity) = (5e-3, 50);
        let mut l = StreamLearner::new(&cfg, arch, 4).unwrap();
        let stream = RandomStream::new(&arch, 500, 50, 1.0, 3);
        let mut replaced = 0;
        for t in 0..2000 {
            let info = l.update(&stream.transition(t % 500));
            replaced += info.actor.replacements + info.critic.replacements;
        }
        (replaced, l.actor_state().params.clone(), l.critic_state().params.clone())
    };
    let outgoing = run(CbpUtility::OutgoingWeights, 0.99);
    assert!(outgoing.0 > 50, "{} replacements", outgoing.0);
    assert!(outgoing == run(CbpUtility::ActivityWeighted, 1.0), "same replacements, same weights");
    assert!(outgoing != run(CbpUtility::ActivityWeighted, 0.99), "the activity factor changes the ranking");
}
