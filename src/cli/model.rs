//! `pointwise model`: the true arm's mass matrix and bias torque at given or
//! random joint states, as JSON, for cross-checks against other engines.

use super::{CliResult, ModelArgs};
use pointwise::model::{Joint2, Scara};
use pointwise::rng::SplitMix64;
use serde::Serialize;

/// One evaluated state.
#[derive(Debug, Serialize)]
struct Evaluation {
    /// Joint angles (rad).
    q_rad: [f64; 2],
    /// Joint rates (rad/s).
    qd_rad_s: [f64; 2],
    /// M(q), row-major (kg·m²).
    mass_matrix: [[f64; 2]; 2],
    /// c(q, qd): Coriolis and centripetal torque (N·m).
    bias_nm: [f64; 2],
}

/// The whole output.
#[derive(Debug, Serialize)]
struct Output {
    /// The arm evaluated (the config's `[arm]`, SI units).
    arm: pointwise::model::ScaraParams,
    states: Vec<Evaluation>,
}

fn evaluate(model: &Scara, q: [f64; 2], qd: [f64; 2]) -> Evaluation {
    let (qv, qdv) = (Joint2::from(q), Joint2::from(qd));
    let m = model.mass_matrix(&qv);
    let c = model.bias(&qv, &qdv);
    Evaluation {
        q_rad: q,
        qd_rad_s: qd,
        mass_matrix: [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]],
        bias_nm: c.into(),
    }
}

/// Prints the evaluations as one JSON document on stdout.
pub fn run(args: &ModelArgs) -> CliResult {
    let scenario = args.scenario.scenario()?;
    let model = scenario.true_model;
    let mut states = Vec::new();
    // Each requires the other: clap refuses one alone as a usage error.
    if let (Some(q), Some(qd)) = (args.q, args.qd) {
        states.push(evaluate(&model, q, qd));
    }
    let mut rng = SplitMix64::new(args.seed);
    let pi = std::f64::consts::PI;
    for _ in 0..args.random {
        let q = [rng.uniform(-pi, pi), rng.uniform(-pi, pi)];
        let qd = [
            rng.uniform(-args.max_rate_rad_s, args.max_rate_rad_s),
            rng.uniform(-args.max_rate_rad_s, args.max_rate_rad_s),
        ];
        states.push(evaluate(&model, q, qd));
    }
    let out = Output {
        arm: *model.params(),
        states,
    };
    outln!("{}", serde_json::to_string(&out)?)?;
    Ok(())
}
