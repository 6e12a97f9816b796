//! FK + Jacobian and IK on the default 15-joint humanoid: the writing task
//! as a trajectory, and cold random reachable targets (the global mode).
//!
//! `cargo bench --bench kinematics`

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ilc_console::config::{LoadedRobot, load_robot};
use ilc_core::ik::{Ik, IkSettings};
use ilc_core::kinematics::Pose;
use ilc_core::nalgebra::Matrix6xX;
use ilc_core::random::Rng;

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

    // Cold targets: forward kinematics of uniform random configurations
    // over the whole joint range, each solved from the reference pose. The
    // success rate and the time distribution are printed; criterion times
    // the humanoid's batch.
    let targets = cold_targets(&robot, 2026);
    print_cold_stats("humanoid", &robot, &targets);
    let arm = load_robot(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/arm7.toml"
    )))
    .unwrap();
    print_cold_stats("arm7", &arm, &cold_targets(&arm, 2026));
    let mut ik = robot.solver();
    let mut group = c.benchmark_group("ik");
    group.sample_size(10);
    group.throughput(Throughput::Elements(targets.len() as u64));
    group.bench_function("cold_random_targets_1000", |b| {
        b.iter(|| {
            for t in &targets {
                std::hint::black_box(ik.solve(t, robot.model.reference()).unwrap());
            }
        })
    });
    group.finish();
}

fn cold_targets(robot: &LoadedRobot, seed: u64) -> Vec<Pose> {
    let mut rng = Rng::new(seed);
    (0..1000)
        .map(|_| {
            let q: Vec<f64> = robot
                .model
                .joints()
                .iter()
                .map(|j| rng.range(j.lower, j.upper))
                .collect();
            robot.model.forward(&q)
        })
        .collect()
}

fn print_cold_stats(name: &str, robot: &LoadedRobot, targets: &[Pose]) {
    let mut ik = robot.solver();
    let mut times = Vec::with_capacity(targets.len());
    let mut solved = 0;
    for t in targets {
        let started = std::time::Instant::now();
        let s = ik.solve(t, robot.model.reference()).unwrap();
        times.push(started.elapsed().as_secs_f64() * 1e3);
        solved += usize::from(s.status.is_solved());
    }
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    println!(
        "ik/cold_random_targets/{name}: solved {solved}/{} ({:.1} %), mean {mean:.3} ms, p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        targets.len(),
        100.0 * solved as f64 / targets.len() as f64,
        times[times.len() / 2],
        times[times.len() * 99 / 100],
        times[times.len() - 1]
    );
}

criterion_group!(kinematics, benches);
criterion_main!(kinematics);
