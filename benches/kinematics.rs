//! FK + Jacobian and IK on the default 15-joint humanoid.
//!
//! `cargo bench --bench kinematics`

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ilc_console::config::load_robot;
use ilc_core::ik::{Ik, IkSettings};
use ilc_core::nalgebra::Matrix6xX;

fn benches(c: &mut Criterion) {
    let robot = load_robot(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/humanoid.toml"))).unwrap();
    let q = robot.model.reference().to_vec();
    let mut jac = Matrix6xX::zeros(robot.model.dof());
    c.bench_function("fk_jacobian/humanoid", |b| {
        b.iter(|| robot.model.forward_with_jacobian(std::hint::black_box(&q), &mut jac))
    });

    // The writing task: 10 s at 120 Hz (1201 samples).
    let targets = robot.lemniscate.as_ref().unwrap().trajectory(120.0).poses;
    let mut group = c.benchmark_group("ik");
    group.sample_size(20);
    group.throughput(Throughput::Elements(targets.len() as u64));
    let mut ik = robot.solver();
    group.bench_function("lemniscate_1201_samples", |b| {
        b.iter(|| ik.solve_trajectory(&targets).unwrap())
    });
    let mut cold = Ik::new(
        robot.model.clone(),
        IkSettings {
            hot_start: false,
            ..robot.ik.clone()
        },
    )
    .unwrap();
    group.bench_function("lemniscate_1201_samples_clarabel_every_qp", |b| {
        b.iter(|| cold.solve_trajectory(&targets).unwrap())
    });
    group.finish();
}

criterion_group!(kinematics, benches);
criterion_main!(kinematics);
