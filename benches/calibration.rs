//! Calibration from 8 recorded trials (4 writing, 4 glass on the default
//! simulated humanoid), and sweep throughput in sessions per second.
//!
//! `cargo bench --bench calibration`

use std::path::Path;
use std::sync::atomic::AtomicBool;

use criterion::{Criterion, criterion_group, criterion_main};
use ilc_console::calibration::{CalibrationJob, load_samples, run_calibration};
use ilc_console::cli::learn::TrialFiles;
use ilc_console::config::{load_robot, load_simulation};
use ilc_console::learning::{LearnerSettings, SimulatedRun, TrialDone, load_task, run_simulated};
use ilc_console::recording::find_recordings;
use ilc_console::sim::Scenario;
use ilc_console::sweep::{SweepPlan, SweepSetting, run_sweep};
use ilc_core::ilc::{LawKind, StopRule};

fn benches(c: &mut Criterion) {
    let config = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/humanoid.toml"));
    let robot = load_robot(config).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for task in ["lemniscate", "glass"] {
        let (reference, payload) = load_task(&robot, task, 120.0).unwrap();
        let mut sim = load_simulation(config).unwrap();
        sim.payload_kg = payload;
        let mut files = TrialFiles::new(&dir.path().join(task), "bench", &robot, &robot, &reference).unwrap();
        let settings = LearnerSettings {
            stop: StopRule {
                patience: 10,
                max_trials: 4,
                ..StopRule::default()
            },
            ..LearnerSettings::default()
        };
        let run = SimulatedRun {
            plant: &robot,
            sim: &sim,
            scenario: Scenario::Identified,
            seed: 1,
            model: &robot,
            reference,
            settings,
        };
        run_simulated(&run, &mut |d: TrialDone<'_>| {
            files.write(d.planned.trial, &d.planned.desired, d.record, None, d.summary.metrics)
        })
        .unwrap();
        files.finish().unwrap();
    }
    let paths = find_recordings(&[dir.path().join("lemniscate"), dir.path().join("glass")]).unwrap();
    assert_eq!(paths.len(), 8);
    let recordings = load_samples(&robot.model, &paths, 200).unwrap();
    let job = CalibrationJob::default();

    let mut group = c.benchmark_group("calibration");
    group.sample_size(10);
    group.bench_function("read_8_recordings", |b| {
        b.iter(|| load_samples(&robot.model, &paths, 200).unwrap())
    });
    group.bench_function("calibrate_8_recordings_200_samples_each", |b| {
        b.iter(|| run_calibration(&robot.model, &recordings, &job).unwrap())
    });
    group.finish();

    // Sweep throughput: 4 sessions (2 laws × 2 seeds) of up to 6 glass trials.
    let (reference, payload) = load_task(&robot, "glass", 120.0).unwrap();
    let mut sim = load_simulation(config).unwrap();
    sim.payload_kg = payload;
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let plan = SweepPlan {
        plant: &robot,
        sim: &sim,
        scenario: Scenario::Identified,
        model: &robot,
        reference: &reference,
        settings: LawKind::ALL
            .iter()
            .map(|&law| SweepSetting {
                law,
                gamma: law.default_gain(),
                cutoff_hz: 1.0,
            })
            .collect(),
        seeds: vec![1, 2],
        stop: StopRule {
            patience: 100,
            max_trials: 6,
            ..StopRule::default()
        },
        target_e_norm: 1e-4,
        jobs,
    };
    let mut group = c.benchmark_group("sweep");
    group.sample_size(10);
    group.throughput(criterion::Throughput::Elements(4));
    group.bench_function(format!("4_sessions_6_glass_trials_{jobs}_threads"), |b| {
        b.iter(|| run_sweep(&plan, &|_, _| {}, &AtomicBool::new(false)).unwrap())
    });
    group.finish();
}

criterion_group!(calibration, benches);
criterion_main!(calibration);
