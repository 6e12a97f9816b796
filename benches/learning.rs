//! One ILC iteration's compute: zero-phase filtering of the 6 error
//! components, the learning law, and the IK of the next 10 s command.
//!
//! `cargo bench --bench learning`

use std::path::Path;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use ilc_console::config::load_robot;
use ilc_core::filter::ZeroPhaseFilter;
use ilc_core::ilc::{Gain, LawKind, Learner, compose};
use ilc_core::nalgebra::Vector6;

fn benches(c: &mut Criterion) {
    let robot = load_robot(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/humanoid.toml"))).unwrap();
    let reference = robot.lemniscate.as_ref().unwrap().trajectory(120.0).poses;
    // A measured trial 1 cm and 20 mrad off, varying along the path.
    let measured: Vec<_> = reference
        .iter()
        .enumerate()
        .map(|(j, r)| {
            let s = (j as f64 * 0.01).sin();
            compose(r, &Vector6::new(0.01 * s, -0.008, 0.005 * s, 0.02, -0.01 * s, 0.015))
        })
        .collect();
    let mut group = c.benchmark_group("ilc_iteration");
    group.sample_size(20);
    for law in LawKind::ALL {
        let learner = Learner::new(
            reference.clone(),
            law,
            Gain::uniform(law.default_gain()).unwrap(),
            Some(ZeroPhaseFilter::paper()),
        )
        .unwrap();
        let mut ik = robot.solver();
        group.bench_function(format!("{}_filter_law_ik_1201_samples", law.as_str()), |b| {
            b.iter_batched(
                || learner.clone(),
                |mut l| {
                    l.update(&measured).unwrap();
                    ik.solve_trajectory(&l.desired()).unwrap()
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(learning, benches);
criterion_main!(learning);
