//! The fast learner against the reference (docs/algorithms/reference.md): every method, with and
//! without LayerNorm (with or without gain and shift), tanh or leaky ReLU, the log-std or the softplus
//! policy head, CBP under both utilities, observation normalisation and reward scaling, on every
//! ISA this CPU runs and in every call order of the stream, over a few hundred synthetic transitions
//! with terminations and truncations.

use common::config::{CbpUtility, LearnerConfig, Method};
use nn::kernels::supported_isas;
use nn::rng::{Role, StreamRng, rng_for, standard_normal};
use nn::{Activation, Arch, Isa, LayerNorm, Net, PolicyHead};
use rand::RngExt;

use super::policy::log_prob;
use super::*;
use crate::{NetUpdate, StreamLearner, Transition};

/// Transitions per run.
const STEPS: usize = 300;
/// Seed of the learners (weights, action noise, CBP).
const SEED: u64 = 17;

/// The tolerances, relative (see [`Deviations`] for what to). Measured over every case × ISA × order
/// with seeds 1–6 and 17 (docs/algorithms/reference.md has the table), the worst deviations are
/// 2·10⁻⁵ for everything the update computes and 1.1·10⁻⁴ for the weights. What remains is f32
/// rounding, the approximated tanh (|error| < 4·10⁻⁷) and the AVX paths' refined `1/√`, amplified
/// where f32 subtracts nearly equal numbers — LayerNorm's backward (L4), the residual critic's
/// `γ·∇V(s′) − ∇V(s)` (A2) — and carried along the trajectory: the two learners drift apart slowly
/// (docs/algorithms/reference.md, "Tolerance"). The margins are ×5 and ×9; a wrong sign or factor
/// anywhere in an update gives deviations of order 1 (`a_broken_update_is_caught`).
const TOL: f64 = 1e-4;
/// The weights' tolerance, relative to the distance the updates moved them ([`weight_tensor_dev`]).
const TOL_WEIGHTS: f64 = 1e-3;

/// The call orders of the stream (learner-proc's `stream.rs` drives the learner in these).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Order {
    /// Lockstep: `act(s)`, `update(s, a, r, s′)`, `act(s′)`, … (one thread).
    Lockstep,
    /// Lockstep, every weight read (and compared) after every update: the pending steps are applied
    /// by flushes instead of by the next forward pass.
    Reading,
    /// Overlapped: `act(s′)` under the weights before `update(s, a, r, s′)`, which runs after.
    Overlapped,
    /// Lockstep with the critic's step owed until its next reader (`update_deferring_critic`).
    Deferred,
    /// World time: `update_deferring_critic`, `act(s′)`, then `prepare(s′, a′)` (the owed critic step,
    /// its pass of s′ and ObGD's early actor trace) or, at an episode end, `settle`.
    WorldTime,
    /// Lockstep with `threads = 2`: the critic's half on a second thread, its pass of s speculated in `act`.
    TwoThreads,
}

const ORDERS: [Order; 6] =
    [Order::Lockstep, Order::Reading, Order::Overlapped, Order::Deferred, Order::WorldTime, Order::TwoThreads];

/// One configuration of the learner.
#[derive(Clone, Copy, Debug)]
struct Case {
    method: Method,
    layer_norm: LayerNorm,
    activation: Activation,
    policy_head: PolicyHead,
    utility: CbpUtility,
    normalise: bool,
}

impl Case {
    fn new(method: Method, layer_norm: bool) -> Self {
        let layer_norm = if layer_norm { LayerNorm::Affine } else { LayerNorm::None };
        Self {
            method,
            layer_norm,
            activation: Activation::Tanh,
            policy_head: PolicyHead::LogStd,
            utility: CbpUtility::OutgoingWeights,
            normalise: false,
        }
    }

    /// The streaming-drl network shape (docs/algorithms/stream-ac.md (S11), (S12)): leaky ReLU after
    /// a LayerNorm without gain and shift.
    fn streaming_drl(method: Method) -> Self {
        Self { layer_norm: LayerNorm::Plain, activation: Activation::LeakyRelu, ..Self::new(method, false) }
    }

    /// The same with the softplus policy head (S13): Elsayed et al.'s `stream_ac_continuous.py` actor.
    fn softplus(self) -> Self {
        Self { policy_head: PolicyHead::Softplus, ..self }
    }
}

/// Small networks whose widths are no multiple of any vector width (tails everywhere) and whose hidden
/// layer has a row count that is no multiple of 4 (the kernels' row blocks); the paper's settings
/// otherwise, but for Adam's lr (3·10⁻⁸ would hardly move a weight in 300 steps), an entropy term for
/// Adam too, and CBP fast enough to replace units within the run.
fn config(case: Case) -> (LearnerConfig, Arch) {
    let mut cfg = LearnerConfig::new(case.method);
    cfg.hidden = 21;
    cfg.hidden_layers = 3;
    cfg.sparsity = 0.5; // with 0.9 a layer of fan-in 7 would start all zero
    if case.method == Method::Adam {
        cfg.lr = Some(1e-3);
        cfg.entropy_coeff = Some(0.01);
    }
    cfg.cbp.maturity = 20;
    cfg.cbp.replacement_rate = 0.01;
    cfg.cbp.utility = case.utility;
    cfg.normalize_obs = case.normalise;
    cfg.scale_reward = case.normalise;
    cfg.activation = case.activation;
    cfg.layer_norm = Some(case.layer_norm);
    cfg.policy_head = case.policy_head;
    let shape = Arch::mlp(7, 3, 21, 3, case.layer_norm);
    let arch = Arch { activation: case.activation, policy_head: case.policy_head, ..shape };
    (cfg, arch)
}

/// A synthetic world: episodes of 3–40 steps, each ended by a termination or a truncation (even
/// odds); Gaussian observations with an offset and a scale per dimension (so that normalisation has
/// work to do) and Gaussian rewards. It ignores the actions.
struct World {
    rng: StreamRng,
    obs: Vec<f32>,
    left: u32,
    terminates: bool,
}

impl World {
    fn new() -> Self {
        Self { rng: rng_for(5, Role::Sim, 0), obs: Vec::new(), left: 0, terminates: false }
    }

    fn observation(&mut self) -> Vec<f32> {
        (0..7).map(|i| 0.3 * i as f32 - 0.5 + (0.5 + 0.25 * i as f32) * standard_normal(&mut self.rng)).collect()
    }

    fn reset(&mut self) -> Vec<f32> {
        self.left = self.rng.random_range(3..=40);
        self.terminates = self.rng.random_bool(0.5);
        self.obs = self.observation();
        self.obs.clone()
    }

    /// (reward, next observation, terminated, truncated)
    fn step(&mut self) -> (f32, Vec<f32>, bool, bool) {
        self.left -= 1;
        let end = self.left == 0;
        self.obs = self.observation();
        (standard_normal(&mut self.rng), self.obs.clone(), end && self.terminates, end && !self.terminates)
    }
}

/// The largest deviations of a run (or of several), each relative:
/// * `action`, `log_prob`, `td`: `|fast − ref|/max(|ref|, 1)` of the sampled action (the reference
///   samples its own with the same ε), of log π(a|s) of the fast learner's action, and of δ, V(s),
///   V(s′) and the reward used;
/// * `step`: `|fast − ref|/|ref|` of each network's α_eff (Adam: lr/(1 − β1^t)) and norm;
/// * `weights`: per tensor, the error beyond f32 storage over the distance the updates moved the
///   tensor ([`weight_tensor_dev`]): the error against the updates, not against the weights;
/// * `state`: per tensor, `max|fast − ref|/max|ref|` of the traces, second and first moments, and
///   of CBP's feature averages.
#[derive(Debug, Clone, Copy, Default)]
struct Deviations {
    action: f64,
    log_prob: f64,
    td: f64,
    step: f64,
    weights: f64,
    state: f64,
    /// Replacements CBP made (identical in both learners, else the run panics).
    replaced: usize,
}

impl Deviations {
    fn max(self, o: Self) -> Self {
        Self {
            action: self.action.max(o.action),
            log_prob: self.log_prob.max(o.log_prob),
            td: self.td.max(o.td),
            step: self.step.max(o.step),
            weights: self.weights.max(o.weights),
            state: self.state.max(o.state),
            replaced: self.replaced.max(o.replaced),
        }
    }

    fn within_tolerance(&self) -> bool {
        let computed = [self.action, self.log_prob, self.td, self.step, self.state].into_iter().fold(0.0, f64::max);
        computed <= TOL && self.weights <= TOL_WEIGHTS
    }
}

fn rel(fast: f64, reference: f64) -> f64 {
    (fast - reference).abs() / reference.abs().max(1.0)
}

/// Per tensor of `net`: `max|fast − ref| / max|ref|`.
fn state_dev(arch: &Arch, net: Net, fast: &[f32], reference: &[f64]) -> f64 {
    assert_eq!(fast.len(), reference.len(), "{net:?}: lengths");
    let mut worst = 0.0f64;
    for t in tensors(arch, net) {
        let r = t.range();
        let scale = r.clone().map(|k| reference[k].abs()).fold(0.0, f64::max);
        let diff = r.clone().map(|k| (fast[k] as f64 - reference[k]).abs()).fold(0.0, f64::max);
        if scale == 0.0 {
            assert_eq!(diff, 0.0, "{net:?} {}: zero in the reference, not in the fast learner", t.name);
        } else {
            worst = worst.max(diff / scale);
        }
    }
    worst
}

/// Per tensor of `net`: `(max|fast − ref| − steps·2⁻²⁴·max|ref|)⁺ / max path`, the weights' error
/// beyond what rounding them to f32 once per step can explain, over the distance the updates moved
/// the tensor (`path`, per element the sum of `|Δθ|` over the reference's steps). The rounding term
/// matters for tensors that sit far from 0 and move little (LayerNorm gains near 1); everywhere else
/// the error is judged against the updates, not against the weights.
fn weight_tensor_dev(arch: &Arch, net: Net, fast: &[f32], reference: &[f64], path: &[f64], steps: usize) -> f64 {
    let mut worst = 0.0f64;
    for t in tensors(arch, net) {
        let r = t.range();
        let moved = r.clone().map(|k| path[k]).fold(0.0, f64::max);
        let scale = r.clone().map(|k| reference[k].abs()).fold(0.0, f64::max);
        let diff = r.clone().map(|k| (fast[k] as f64 - reference[k]).abs()).fold(0.0, f64::max);
        if moved == 0.0 {
            assert_eq!(diff, 0.0, "{net:?} {}: the reference did not move it, the fast learner did", t.name);
            continue;
        }
        let rounding = steps as f64 * (f32::EPSILON as f64 / 2.0) * scale;
        worst = worst.max((diff - rounding).max(0.0) / moved);
    }
    worst
}

fn tensors(arch: &Arch, net: Net) -> Vec<nn::TensorSpec> {
    match net {
        Net::Actor => arch.actor_tensors(),
        Net::Critic => arch.critic_tensors(),
    }
}

fn step_dev(fast: &NetUpdate, reference: &RefNetUpdate) -> f64 {
    let step = (fast.step_size as f64 - reference.step_size).abs() / reference.step_size;
    step.max(rel(fast.norm, reference.norm))
}

/// `act` on both learners (the fast learner's action goes on to both), its deviations noted.
fn act_both(fast: &mut StreamLearner, reference: &mut ReferenceLearner, obs: &[f32], dev: &mut Deviations) -> Vec<f32> {
    let mut a = vec![0.0f32; fast.arch().act_dim];
    fast.act(obs, &mut a);
    let fast_log_prob = fast.last_act_policy().log_prob(&a);
    let (a_ref, pi_ref) = reference.act(obs);
    let a64 = to64(&a);
    let ref_log_prob = log_prob(&pi_ref.mean, &pi_ref.log_std, &a64);
    for (f, r) in a64.iter().zip(&a_ref) {
        dev.action = dev.action.max(rel(*f, *r));
    }
    dev.log_prob = dev.log_prob.max(rel(fast_log_prob, ref_log_prob));
    a
}

/// The distance every reference weight has moved: `Σ |Δθ|` over its steps, per element.
struct Path {
    last: [Vec<f64>; 2],
    path: [Vec<f64>; 2],
    steps: usize,
}

impl Path {
    fn new(reference: &ReferenceLearner) -> Self {
        let zeros = |v: &[f64]| vec![0.0; v.len()];
        Self {
            last: [reference.actor.theta.clone(), reference.critic.theta.clone()],
            path: [zeros(&reference.actor.theta), zeros(&reference.critic.theta)],
            steps: 0,
        }
    }

    fn add(&mut self, reference: &ReferenceLearner) {
        for (k, theta) in [&reference.actor.theta, &reference.critic.theta].into_iter().enumerate() {
            for ((p, last), w) in self.path[k].iter_mut().zip(&mut self.last[k]).zip(theta) {
                *p += (w - *last).abs();
                *last = *w;
            }
        }
        self.steps += 1;
    }
}

/// Weights of both networks against the reference's (the fast learner's pending steps applied).
fn weight_dev(fast: &mut StreamLearner, reference: &ReferenceLearner, path: &Path, dev: &mut Deviations) {
    let arch = fast.arch();
    let a =
        weight_tensor_dev(&arch, Net::Actor, fast.actor_params(), &reference.actor.theta, &path.path[0], path.steps);
    let c =
        weight_tensor_dev(&arch, Net::Critic, fast.critic_params(), &reference.critic.theta, &path.path[1], path.steps);
    dev.weights = dev.weights.max(a).max(c);
}

/// Run `case` on `isa` in `order`, both learners on the same stream; panics if CBP's choices differ,
/// returns the deviations. `break_at`: from that update on, the fast learner's policy steps on −δ
/// (its test hook), to show that a broken update is caught.
fn run(case: Case, isa: Isa, order: Order, break_at: Option<usize>) -> Deviations {
    let (mut cfg, arch) = config(case);
    cfg.threads = if order == Order::TwoThreads { 2 } else { 1 };
    let mut fast = StreamLearner::with_isa(&cfg, arch, SEED, isa).unwrap();
    let (actor0, critic0) = (fast.actor_params().to_vec(), fast.critic_params().to_vec());
    let mut reference = ReferenceLearner::new(&cfg, arch, SEED, &actor0, &critic0);
    let mut path = Path::new(&reference);
    let deferring = matches!(order, Order::Deferred | Order::WorldTime) && fast.can_prepare();
    let mut dev = Deviations::default();
    let mut world = World::new();
    let mut obs = world.reset();
    let mut action = act_both(&mut fast, &mut reference, &obs, &mut dev);
    if order == Order::WorldTime {
        fast.prepare(&obs, &action);
    }
    let mut ends = [0usize; 2]; // terminations, truncations
    let mut ref_critic_replaced = Vec::new(); // the reference's critic replacements of the last update
    for step in 0..STEPS {
        if break_at == Some(step) {
            fast.negate_delta_for_testing();
        }
        let (reward, next_obs, terminated, truncated) = world.step();
        let done = terminated || truncated;
        ends[0] += terminated as usize;
        ends[1] += truncated as usize;
        let t = Transition { obs: &obs, action: &action, reward, next_obs: &next_obs, terminated, truncated };
        let next_action =
            (order == Order::Overlapped && !done).then(|| act_both(&mut fast, &mut reference, &next_obs, &mut dev));
        let info = match order {
            Order::Deferred | Order::WorldTime => fast.update_deferring_critic(&t),
            _ => fast.update(&t),
        };
        let r = reference.update(&t);
        path.add(&reference);

        let ctx = || format!("{case:?} {isa:?} {order:?} step {step}");
        for (f, r) in [(info.delta, r.delta), (info.value, r.value), (info.next_value, r.next_value)] {
            dev.td = dev.td.max(rel(f as f64, r));
        }
        dev.td = dev.td.max(rel(info.reward as f64, r.reward));
        dev.step = dev.step.max(step_dev(&info.actor, &r.actor));
        if !deferring {
            dev.step = dev.step.max(step_dev(&info.critic, &r.critic));
        }
        // CBP must replace the same units: its random draws are shared, so all else follows.
        let (fast_actor, fast_critic) = fast.last_replacements();
        let units = |v: &[crate::Replacement]| v.iter().map(|r| (r.layer, r.unit)).collect::<Vec<_>>();
        assert_eq!(units(fast_actor), r.actor.replaced, "{}: the actor's CBP replacements", ctx());
        // An owed critic step runs (and replaces) at the start of the next update or in `prepare`.
        let ref_critic = if deferring { &ref_critic_replaced } else { &r.critic.replaced };
        assert_eq!(&units(fast_critic), ref_critic, "{}: the critic's CBP replacements", ctx());
        dev.replaced += r.actor.replaced.len() + r.critic.replaced.len();
        ref_critic_replaced = r.critic.replaced.clone();
        if order == Order::Reading {
            weight_dev(&mut fast, &reference, &path, &mut dev);
        }

        if step + 1 == STEPS {
            break; // the stream stops: no next action (and nothing prepared)
        }
        if done {
            if order == Order::WorldTime {
                fast.settle();
            }
            obs = world.reset();
            action = act_both(&mut fast, &mut reference, &obs, &mut dev);
        } else {
            action = match next_action {
                Some(a) => a,
                None => act_both(&mut fast, &mut reference, &next_obs, &mut dev),
            };
            obs = next_obs;
        }
        if order == Order::WorldTime {
            fast.prepare(&obs, &action);
        }
    }

    assert!(ends[0] >= 3 && ends[1] >= 3, "the stream ends episodes both ways: {ends:?}");

    // After the run: the weights, and every optimizer and CBP state.
    weight_dev(&mut fast, &reference, &path, &mut dev);
    for (net, fast_state, ref_net) in [
        (Net::Actor, fast.actor_state().clone(), &reference.actor),
        (Net::Critic, fast.critic_state().clone(), &reference.critic),
    ] {
        let pairs: [(&[f32], &[f64]); 3] = [
            (&fast_state.trace, &ref_net.z),
            (&fast_state.second_moment, &ref_net.v),
            (&fast_state.first_moment, &ref_net.m),
        ];
        for (f, r) in pairs {
            if !f.is_empty() {
                dev.state = dev.state.max(state_dev(&arch, net, f, r));
            }
        }
        if let (Some(f), Some(r)) = (&fast_state.cbp, &ref_net.cbp) {
            for (fl, rl) in f.layers.iter().zip(&r.layers) {
                assert_eq!(fl.ages, rl.ages, "{case:?} {isa:?} {order:?} {net:?}: CBP ages");
                let scale = rl.features.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let diff = fl.features.iter().zip(&rl.features).fold(0.0f64, |m, (f, r)| m.max((*f as f64 - r).abs()));
                dev.state = dev.state.max(diff / scale);
            }
        }
    }
    dev
}

/// Every ISA × order for `case`; asserts the tolerance and prints the worst deviations.
fn check(case: Case) {
    let mut worst = Deviations::default();
    for isa in supported_isas() {
        for order in ORDERS {
            let dev = run(case, isa, order, None);
            assert!(
                dev.within_tolerance(),
                "{case:?} {isa:?} {order:?}: deviations beyond {TOL:e} (weights {TOL_WEIGHTS:e}): {dev:?}"
            );
            worst = worst.max(dev);
        }
    }
    if case.method == Method::AdaptiveObGdCbp {
        assert!(worst.replaced > 20, "{case:?}: CBP replaced units within the run ({})", worst.replaced);
    }
    eprintln!("{case:?} on {:?} × {} orders: worst {worst:?}", supported_isas(), ORDERS.len());
}

#[test]
fn obgd_matches_the_reference() {
    check(Case::new(Method::ObGd, false));
}

#[test]
fn obgd_with_layer_norm_matches_the_reference() {
    check(Case::new(Method::ObGd, true));
}

#[test]
fn adaptive_obgd_matches_the_reference() {
    check(Case::new(Method::AdaptiveObGd, false));
}

#[test]
fn adaptive_obgd_ln_matches_the_reference() {
    check(Case::new(Method::AdaptiveObGdLn, true));
}

#[test]
fn adaptive_obgd_cbp_matches_the_reference() {
    check(Case::new(Method::AdaptiveObGdCbp, false));
    check(Case { utility: CbpUtility::ActivityWeighted, ..Case::new(Method::AdaptiveObGdCbp, false) });
}

#[test]
fn adam_matches_the_reference() {
    check(Case::new(Method::Adam, false));
}

#[test]
fn adam_with_layer_norm_matches_the_reference() {
    check(Case::new(Method::Adam, true));
}

#[test]
fn normalised_observations_and_scaled_rewards_match_the_reference() {
    for method in [Method::ObGd, Method::AdaptiveObGd, Method::AdaptiveObGdCbp, Method::AdaptiveObGdLn, Method::Adam] {
        check(Case { normalise: true, ..Case::new(method, method.layer_norm()) });
    }
}

#[test]
fn leaky_relu_plain_layer_norm_matches_the_reference() {
    for method in [Method::ObGd, Method::AdaptiveObGd, Method::Adam] {
        check(Case::streaming_drl(method));
    }
}

#[test]
fn leaky_relu_alone_and_plain_layer_norm_alone_match_the_reference() {
    check(Case { activation: Activation::LeakyRelu, ..Case::new(Method::AdaptiveObGdLn, true) });
    check(Case { activation: Activation::LeakyRelu, ..Case::new(Method::ObGd, false) });
    check(Case { layer_norm: LayerNorm::Plain, ..Case::new(Method::AdaptiveObGd, false) });
}

#[test]
fn streaming_drl_networks_with_normalisation_match_the_reference() {
    check(Case { normalise: true, ..Case::streaming_drl(Method::ObGd) });
}

#[test]
fn softplus_head_matches_the_reference() {
    // The halfcheetah config's learner (normalised, so the fast learner neither defers nor prepares),
    // the same without normalisation (prepare skips the actor), then the other optimizers and shapes.
    check(Case { normalise: true, ..Case::streaming_drl(Method::ObGd).softplus() });
    check(Case::streaming_drl(Method::ObGd).softplus());
    check(Case::new(Method::AdaptiveObGd, false).softplus());
    check(Case::new(Method::AdaptiveObGdLn, true).softplus());
    check(Case::streaming_drl(Method::Adam).softplus());
}

#[test]
fn a_broken_update_is_caught() {
    // The fast learner's policy stepping on −δ from update 150 on (its own test hook): far outside the
    // tolerance in every optimizer, in the weights and in what the update computes.
    for method in [Method::ObGd, Method::AdaptiveObGd, Method::Adam] {
        let dev = run(Case::new(method, false), Isa::Portable, Order::Lockstep, Some(150));
        assert!(!dev.within_tolerance(), "{method:?}: a flipped policy step went unnoticed: {dev:?}");
        assert!(dev.weights > 10.0 * TOL_WEIGHTS && dev.action > 10.0 * TOL, "{method:?}: barely noticed: {dev:?}");
    }
    let dev = run(Case::streaming_drl(Method::ObGd).softplus(), Isa::Portable, Order::Lockstep, Some(150));
    assert!(dev.weights > 10.0 * TOL_WEIGHTS && dev.action > 10.0 * TOL, "softplus: barely noticed: {dev:?}");
}
