//! Monte Carlo of the paper's four steps on noisy synthetic axes.
//!
//! `cargo run --release -p legcal-tests --example identify_monte_carlo -- [TRIALS] [FIRST_SEED]`
//!
//! Paper-like mechanism and camera, 5 photos per locked actuator + 20 free, noise per bar:
//! direction 0.02° (in the image and towards the camera), lateral 0.005 mm, depth 0.5 mm.
//! Prints each parameter's bias, standard deviation and RMS error over the trials (mm), and
//! the mean standard deviation the tool itself reports (first-order propagation of the axes'
//! covariances), with their ratio.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test and benchmark code: a failure should stop it loudly

use std::time::Instant;

use legcal_identify::{four_step_planned, plan, uncertainty};
use legcal_synth::{generate, Scenario};
use legcal_tests::{errors, ErrorStats};
use rayon::prelude::*;

fn main() {
    let mut args = std::env::args().skip(1);
    let trials: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
    let first_seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(1000);
    let scenario = Scenario::paper_like();
    let started = Instant::now();
    let results: Vec<([f64; 7], [f64; 7])> = (first_seed..first_seed + trials)
        .into_par_iter()
        .map(|seed| {
            let set = generate(&scenario, seed).expect("the paper-like scenario generates");
            let (plan, _) = plan(&set.photos).expect("a complete synthetic set plans");
            let estimate = four_step_planned(&set.photos, &plan).expect("four steps run");
            let std = uncertainty::propagate(&set.photos, &plan)
                .map(|c| uncertainty::std_devs(&c).to_array())
                .unwrap_or([f64::NAN; 7]);
            (errors(&estimate.params, &scenario.truth), std)
        })
        .collect();
    let elapsed = started.elapsed();
    let errors: Vec<[f64; 7]> = results.iter().map(|r| r.0).collect();
    let stats = ErrorStats::of(&errors);
    let reported: [f64; 7] =
        std::array::from_fn(|i| results.iter().map(|r| r.1[i]).sum::<f64>() / results.len() as f64);
    println!(
        "four-step identification, {trials} trials (seeds {first_seed}..{}), {:.1} s on {} threads",
        first_seed + trials - 1,
        elapsed.as_secs_f64(),
        rayon::current_num_threads()
    );
    print!("{}", stats.table_mm(Some(("reported std mm", &reported))));
    println!("empirical std / reported std:");
    for (i, name) in legcal_model::PARAM_NAMES.iter().enumerate() {
        println!("  {name:<4} {:.2}", stats.std[i] / reported[i]);
    }
}
