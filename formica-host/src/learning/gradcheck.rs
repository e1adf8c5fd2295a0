//! Central finite-difference checks of the hand-written gradients (docs/training.md): every
//! parameter tensor of [`crate::nn::Net`] against `(L(θ + h e_i) − L(θ − h e_i)) / 2h` in f64.
//!
//! Used by the tests of `nn`, `loss` and `train` for the Phase 1 and Phase 2 losses; use it
//! for any new Phase 2 loss too: write the loss generic over [`Real`] (or in f64), hand
//! [`check_tensors`] a closure that runs forward, loss and backward, and assert on the
//! per-tensor errors.
//!
//! Error measure per tensor: `‖g_fd − g‖₂ / max(‖g_fd‖₂, ‖g‖₂, floor)`, so tensors whose
//! gradient is numerically zero do not divide by zero. Cost: 2 evaluations per parameter.

use crate::nn::{Net, Real, Workspace};

/// Finite-difference comparison of one tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorCheck {
    /// Tensor name (see [`Net::tensors`]).
    pub name: String,
    /// Entries.
    pub len: usize,
    /// Relative error (module header).
    pub rel_error: f64,
    /// ‖g‖₂ of the analytic gradient.
    pub norm: f64,
}

/// Checks `loss` at `params`: `loss(θ, Some(grads))` must return L(θ) and add ∂L/∂θ into
/// `grads` (zeroed by the caller here); `loss(θ, None)` returns L(θ) only.
pub fn check_tensors<F>(net: &Net, params: &[f64], h: f64, floor: f64, loss: F) -> Vec<TensorCheck>
where
    F: Fn(&[f64], Option<&mut [f64]>) -> f64,
{
    let mut grads = vec![0.0; params.len()];
    loss(params, Some(&mut grads));
    let mut theta = params.to_vec();
    net.tensors()
        .into_iter()
        .map(|t| {
            let (mut diff, mut nfd, mut nan) = (0.0f64, 0.0f64, 0.0f64);
            for i in t.offset..t.offset + t.len {
                let orig = theta[i];
                theta[i] = orig + h;
                let up = loss(&theta, None);
                theta[i] = orig - h;
                let down = loss(&theta, None);
                theta[i] = orig;
                let fd = (up - down) / (2.0 * h);
                diff += (fd - grads[i]).powi(2);
                nfd += fd * fd;
                nan += grads[i] * grads[i];
            }
            let denom = nfd.sqrt().max(nan.sqrt()).max(floor);
            TensorCheck {
                name: t.name,
                len: t.len,
                rel_error: diff.sqrt() / denom,
                norm: nan.sqrt(),
            }
        })
        .collect()
}

/// Forward, then a loss of the logits with its gradient, then backward: the closure that
/// [`check_tensors`] needs, for a loss `f(logits, dlogits) -> L`.
pub fn through_net<R: Real>(
    net: &Net,
    params: &[R],
    feats: &[R],
    grads: Option<&mut [R]>,
    f: impl Fn(&[R], Option<&mut [R]>) -> R,
) -> R {
    let mut ws = Workspace::new();
    net.forward(params, feats, &mut ws);
    let logits = ws.logits().to_vec();
    match grads {
        None => f(&logits, None),
        Some(g) => {
            let mut dl = vec![R::ZERO; logits.len()];
            let l = f(&logits, Some(&mut dl));
            net.backward(params, &mut ws, &dl, g);
            l
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loss::{coverage, cross_entropy, tar, Coverage, TarConfig, TarRobot, TarScratch};
    use crate::nn::{scenario_features, softmax_rows};
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};
    use formica_core::density::histogram;
    use formica_core::grid::BINS;
    use formica_core::model::{Shape, INPUTS, LAYERS};
    use rand::SeedableRng;

    const TINY: Shape = Shape {
        inputs: INPUTS as u32,
        dim: 4,
        inducing: 3,
        heads: 2,
        ff: 6,
        head_hidden: 5,
        bins: BINS as u32,
        layers: LAYERS as u32,
    };

    /// A small scenario: the first 12 tasks of a small-preset training scenario.
    fn data() -> (crate::scenario::ScenarioData, Vec<f64>) {
        let p = ScenarioParams {
            tasks: 12,
            ..ScenarioParams::preset(Preset::Small)
        };
        let s = generate(&p, Domain::Train, 99, 0);
        let feats = scenario_features(&s.core().unwrap());
        (s, feats)
    }

    fn report(checks: &[TensorCheck], bound: f64) {
        for c in checks {
            println!(
                "{:24} n={:4} rel={:.2e} |g|={:.2e}",
                c.name, c.len, c.rel_error, c.norm
            );
        }
        let worst = checks.iter().map(|c| c.rel_error).fold(0.0, f64::max);
        println!("worst relative error {worst:.2e}");
        let largest = checks.iter().map(|c| c.norm).fold(0.0, f64::max);
        for c in checks {
            assert!(
                c.rel_error <= bound,
                "{}: relative error {:.3e}",
                c.name,
                c.rel_error
            );
            // Key biases add the same q·b_k to every score of a query: the softmax ignores
            // them, so their gradient is exactly zero (checked above against the floor).
            if !c.name.ends_with("key.bias") {
                assert!(
                    c.norm > 1e-7 * largest,
                    "{}: zero gradient, the check would be empty",
                    c.name
                );
            }
        }
    }

    #[test]
    fn phase1_gradient_matches_finite_differences() {
        let net = Net::new(TINY).unwrap();
        let params: Vec<f64> = net.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let (s, feats) = data();
        let core = s.core().unwrap();
        let bids = s.bid_matrix();
        let t = s.tasks.len();
        let mut targets = Vec::new();
        for j in 0..t {
            let mut h = [0.0f32; BINS];
            histogram(
                (0..s.robots.len()).map(|i| bids[i * t + j] * core.to_normalised()),
                &mut h,
            );
            targets.extend(h.iter().map(|&v| f64::from(v)));
        }
        let checks = check_tensors(&net, &params, 1e-5, 1e-7, |th, g| {
            through_net(&net, th, &feats, g, |z, dz| {
                cross_entropy(z, &targets, BINS, dz)
            })
        });
        report(&checks, 1e-3);
    }

    #[test]
    fn phase2_gradient_matches_finite_differences() {
        let net = Net::new(TINY).unwrap();
        let params: Vec<f64> = net.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(6));
        let (s, feats) = data();
        let core = s.core().unwrap();
        let t = s.tasks.len();
        let k = 3;
        let bids: Vec<f64> = s.bid_matrix()[k * t..(k + 1) * t]
            .iter()
            .map(|&b| f64::from(b))
            .collect();
        let rewards: Vec<f64> = s.tasks.iter().map(|t| f64::from(t.reward)).collect();
        let to_norm = f64::from(core.to_normalised());
        // q̂ is held at its value for the initial parameters (no gradient through it)
        let mut ws = Workspace::new();
        net.forward(&params, &feats, &mut ws);
        let mut probs = vec![0.0; t * BINS];
        softmax_rows(ws.logits(), BINS, &mut probs);
        let bn: Vec<f64> = bids.iter().map(|b| b * to_norm).collect();
        let qhat = coverage(&probs, &bn, s.world.robots);
        // every reading of the loss: paper, and the alternatives (lambda ≠ 0, bid units, …)
        use crate::loss::{BetaUnits, HClamp, LossWeight, Normalisation, TakeCap};
        let variants = [
            (TarConfig::PAPER, 0.0),
            (
                TarConfig {
                    normalisation: Normalisation::Unit,
                    weight: LossWeight::Bid,
                    take_cap: TakeCap::None,
                    ..TarConfig::PAPER
                },
                0.3,
            ),
            (
                TarConfig {
                    beta_units: BetaUnits::Bid,
                    h_clamp: HClamp::Relu,
                    shift: 0.0,
                    beta: 20.0,
                    ..TarConfig::PAPER
                },
                -0.2,
            ),
        ];
        for (cfg, lambda) in variants {
            println!("{cfg:?} λ = {lambda}");
            let robot = TarRobot {
                bids: &bids,
                rewards: &rewards,
                to_normalised: to_norm,
                capacity: 0.5,
                lambda,
            };
            let checks = check_tensors(&net, &params, 1e-5, 1e-7, |th, g| {
                through_net(&net, th, &feats, g, |z, dz| {
                    let mut sc = TarScratch::default();
                    tar(&cfg, &robot, z, Coverage::Given(&qhat), &mut sc, dz).loss
                })
            });
            report(&checks, 1e-3);
        }
    }
    /// The `best` preset's swarm loss (`crate::swarm_loss`): every robot of the scenario,
    /// 5 robots and 12 tasks, capacity lowered to 0.15 so that it binds for every robot; λ held at
    /// its value for the initial parameters (the constant-λ gradient), and λ re-solved at
    /// every evaluation (the implicit gradient, which the finite differences then see).
    #[test]
    fn swarm_gradient_matches_finite_differences() {
        use crate::swarm_loss::{swarm_loss, LambdaGrad, Lambdas, SwarmConfig, SwarmInput};
        let net = Net::new(TINY).unwrap();
        let mut params: Vec<f64> = net.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(7));
        // a third of each density at "not taken" (bin 0: the last 64 parameters are the
        // head's output bias), so that F̂^(N−1) is not negligible and the gradient is well
        // above the rounding of the finite differences
        let n = params.len();
        params[n - BINS] += 3.0;
        let p = ScenarioParams {
            tasks: 12,
            robots: 5,
            ..ScenarioParams::preset(Preset::Small)
        };
        let s = generate(&p, Domain::Train, 99, 0);
        let core = s.core().unwrap();
        let feats = scenario_features(&core);
        let caps = vec![0.15f32; s.robots.len()];
        let input = SwarmInput::new(&s.bid_matrix(), &caps, core.to_normalised());
        for (beta, lambda_grad) in [
            (30.0, LambdaGrad::Constant),
            (30.0, LambdaGrad::Implicit),
            (8.0, LambdaGrad::Implicit),
        ] {
            let cfg = SwarmConfig { beta, lambda_grad };
            let mut ws = Workspace::new();
            net.forward(&params, &feats, &mut ws);
            let mut sc = Default::default();
            let v0 = swarm_loss(&cfg, &input, ws.logits(), Lambdas::Solve, &mut sc, None);
            assert!(v0.lambdas.iter().all(|l| l.is_finite()), "{:?}", v0.lambdas);
            println!("{cfg:?}: loss {:.6}, λ {:?}", v0.loss, v0.lambdas);
            // λ re-solved in every evaluation carries rounding noise of ~1e-16: a larger
            // step keeps it below the tiny key-weight gradients (truncation is O(h²))
            let h = match lambda_grad {
                LambdaGrad::Constant => 1e-5,
                LambdaGrad::Implicit => 3e-5,
            };
            // and the floor of the relative error: the implicit gradient of the key weights is
            // ~1e-6 of the largest one (the common part of the ratios cancels), at the noise
            // level of the differences; measure those against 1e-7 (1e-5 of the largest)
            let floor = match lambda_grad {
                LambdaGrad::Constant => 1e-9,
                LambdaGrad::Implicit => 1e-7,
            };
            let checks = check_tensors(&net, &params, h, floor, |th, g| {
                through_net(&net, th, &feats, g, |z, dz| {
                    let lambdas = match lambda_grad {
                        LambdaGrad::Constant => Lambdas::Given(&v0.lambdas),
                        LambdaGrad::Implicit => Lambdas::Solve,
                    };
                    let mut sc = Default::default();
                    swarm_loss(&cfg, &input, z, lambdas, &mut sc, dz).loss
                })
            });
            report(&checks, 1e-3);
        }
    }
}
