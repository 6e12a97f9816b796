//! The simulated world: one plant and one motion-capture system on a shared
//! simulated clock, exposed only through the robot-link and mocap traits.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use ilc_core::kinematics::RobotModel;
use ilc_core::markers::fit_rigid;
use ilc_core::nalgebra::{Point3, Vector3};
use ilc_core::random::Rng;

use super::config::{Scenario, SimConfig};
use super::plant::Plant;
use crate::mocap::{MocapError, MocapFrame, MocapSource};
use crate::robot::{JointState, LinkError, RobotLink, RobotStatus};

struct MocapSim {
    period_s: f64,
    latency_s: f64,
    noise_m: f64,
    markers: Vec<Vector3<f64>>,
    dropout_probability: f64,
    dropout_frames: u32,
    occluded_for: u32,
    captures: u64,
    rng: Rng,
    /// (delivery time, frame)
    in_flight: VecDeque<(f64, MocapFrame)>,
}

struct World {
    plant: Plant,
    mocap: MocapSim,
    steps: u64,
    commands: u64,
    last_seq: u64,
    /// Told to hold and not commanded since.
    holding: bool,
    period_s: f64,
}

impl World {
    fn now_s(&self) -> f64 {
        self.steps as f64 * self.plant.servo_dt_s
    }

    /// Runs the servo (and the cameras) until `until_s`.
    fn advance_to(&mut self, until_s: f64) {
        let dt = self.plant.servo_dt_s;
        while self.now_s() + 0.5 * dt < until_s {
            self.plant.step();
            self.steps += 1;
            let now = self.now_s();
            while (self.mocap.captures as f64) * self.mocap.period_s <= now + 1e-12 {
                let capture_s = self.mocap.captures as f64 * self.mocap.period_s;
                self.mocap.captures += 1;
                let frame = self.capture(capture_s);
                self.mocap
                    .in_flight
                    .push_back((capture_s + self.mocap.latency_s, frame));
            }
        }
    }

    fn capture(&mut self, capture_time_s: f64) -> MocapFrame {
        let m = &mut self.mocap;
        if m.occluded_for == 0 && m.dropout_probability > 0.0 && m.rng.uniform() < m.dropout_probability {
            m.occluded_for = m.dropout_frames.max(1);
        }
        let world_from_tool = self.plant.tool_pose();
        let measured: Vec<Vector3<f64>> = m
            .markers
            .iter()
            .map(|b| {
                let p = (world_from_tool * Point3::from(*b)).coords;
                p + Vector3::new(m.rng.normal(), m.rng.normal(), m.rng.normal()) * m.noise_m
            })
            .collect();
        if m.occluded_for > 0 {
            m.occluded_for -= 1;
            return MocapFrame {
                capture_time_s,
                pose: None,
            };
        }
        let pose = fit_rigid(&m.markers, &measured).ok().map(|f| f.world_from_body);
        MocapFrame { capture_time_s, pose }
    }
}

/// The simulated robot behind the [`RobotLink`] trait. Each `send` advances
/// the simulated clock by one control period.
pub struct SimLink {
    world: Arc<Mutex<World>>,
    joints: usize,
}

/// The simulated motion capture behind the [`MocapSource`] trait.
pub struct SimMocap {
    world: Arc<Mutex<World>>,
    rate_hz: f64,
}

/// Builds a simulated robot for `model` with hidden errors drawn from `seed`.
pub fn simulate(
    model: &RobotModel,
    config: &SimConfig,
    scenario: Scenario,
    seed: u64,
    period_s: f64,
) -> (SimLink, SimMocap) {
    let mc = &config.mocap;
    let world = World {
        plant: Plant::new(model, config, scenario, seed),
        mocap: MocapSim {
            period_s: 1.0 / mc.rate_hz,
            latency_s: mc.latency_s,
            noise_m: mc.marker_noise_m,
            markers: mc.markers_in_tool_m.iter().map(|m| Vector3::from(*m)).collect(),
            dropout_probability: mc.dropout_probability,
            dropout_frames: mc.dropout_frames,
            occluded_for: 0,
            captures: 0,
            rng: Rng::derive(seed, "sim/mocap"),
            in_flight: VecDeque::new(),
        },
        steps: 0,
        commands: 0,
        last_seq: 0,
        holding: true,
        period_s,
    };
    let world = Arc::new(Mutex::new(world));
    (
        SimLink {
            world: world.clone(),
            joints: model.dof(),
        },
        SimMocap {
            world,
            rate_hz: mc.rate_hz,
        },
    )
}

impl RobotLink for SimLink {
    fn joint_count(&self) -> usize {
        self.joints
    }
    fn period_s(&self) -> f64 {
        self.world.lock().expect("sim lock").period_s
    }
    fn send(&mut self, seq: u64, positions: &[f64]) -> Result<(), LinkError> {
        if positions.len() != self.joints {
            return Err(LinkError::JointCount {
                expected: self.joints,
                got: positions.len(),
            });
        }
        let mut w = self.world.lock().expect("sim lock");
        w.plant.set_target(positions);
        w.commands += 1;
        w.last_seq = seq;
        w.holding = false;
        let until = w.now_s() + w.period_s;
        w.advance_to(until);
        Ok(())
    }
    fn state(&mut self) -> Result<JointState, LinkError> {
        let mut w = self.world.lock().expect("sim lock");
        let positions = w.plant.measure();
        Ok(JointState {
            time_s: w.now_s(),
            command_seq: w.last_seq,
            positions,
            status: if w.holding {
                RobotStatus::Holding
            } else {
                RobotStatus::Tracking
            },
        })
    }
    fn hold(&mut self) -> Result<(), LinkError> {
        let mut w = self.world.lock().expect("sim lock");
        w.plant.hold();
        w.holding = true;
        Ok(())
    }
    fn describe(&self) -> String {
        "simulator (in-process)".into()
    }
}

impl SimMocap {
    /// Lets simulated time pass without commands (the servo holds its target).
    pub fn wait(&self, duration_s: f64) {
        let mut w = self.world.lock().expect("sim lock");
        let until = w.now_s() + duration_s;
        w.advance_to(until);
    }
}

impl MocapSource for SimMocap {
    fn poll(&mut self) -> Result<Vec<MocapFrame>, MocapError> {
        let mut w = self.world.lock().expect("sim lock");
        let now = w.now_s();
        let mut out = Vec::new();
        while w.mocap.in_flight.front().is_some_and(|(t, _)| *t <= now + 1e-12) {
            out.push(w.mocap.in_flight.pop_front().expect("checked").1);
        }
        Ok(out)
    }
    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }
    fn idle(&mut self, duration_s: f64) {
        self.wait(duration_s);
    }
    fn describe(&self) -> String {
        "simulator (in-process)".into()
    }
}
