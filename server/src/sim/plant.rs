//! The true robot: perturbed kinematics, gravity deflection, a 1 kHz position
//! servo closed on imperfect sensors, and noisy joint measurements.

use ilc_core::kinematics::{Pose, RobotModel};
use ilc_core::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use ilc_core::random::Rng;

use super::config::{Scenario, SimConfig};

const GRAVITY_M_S2: f64 = 9.81;
/// Mechanical stops sit a little beyond the software limits.
const HARD_STOP_MARGIN: f64 = 0.02;

/// A simulated robot's hidden joint errors: the true joint angle is
/// `(reading − bias) / gain + offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointErrors {
    pub offsets: Vec<f64>,
    pub gains: Vec<f64>,
    pub biases: Vec<f64>,
}

pub(super) struct Plant {
    truth: RobotModel,
    /// θ_true = θ_servo + offset: the zero of each joint is not where the model says.
    offsets: Vec<f64>,
    /// Sensor: reading = gain·θ_servo + bias.
    gain: Vec<f64>,
    bias: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    pos: Vec<f64>,
    vel: Vec<f64>,
    target: Vec<f64>,
    omega: f64,
    zeta: f64,
    pub(super) servo_dt_s: f64,
    masses: Vec<f64>,
    compliance: Vec<f64>,
    compliance_variation: f64,
    compliance_correlation_s: f64,
    /// Ornstein–Uhlenbeck state of the supply-pressure variation (unit variance).
    pressure: f64,
    joint_noise: f64,
    noise: Rng,
    pressure_rng: Rng,
}

fn small_rotation(rng: &mut Rng, sigma: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sigma)
}

impl Plant {
    pub fn new(model: &RobotModel, config: &SimConfig, scenario: Scenario, seed: u64) -> Plant {
        let n = model.dof();
        let mut geometry = Rng::derive(seed, "sim/geometry");
        let l = config.link_length_error_m;
        let a = config.axis_misalignment_rad;
        let truth = model.with_adjusted_geometry(
            |_, t| {
                let dt = Vector3::new(geometry.normal(), geometry.normal(), geometry.normal()) * l;
                Isometry3::from_parts(
                    Translation3::from(t.translation.vector + dt),
                    small_rotation(&mut geometry, a) * t.rotation,
                )
            },
            |_, axis| *axis,
        );
        let mut joints = Rng::derive(seed, "sim/joints");
        let offsets = (0..n).map(|_| joints.normal() * config.joint_offset_rad).collect();
        let mut gain: Vec<f64> = (0..n).map(|_| 1.0 + joints.normal() * config.pot_gain_error).collect();
        let mut bias: Vec<f64> = (0..n).map(|_| joints.normal() * config.pot_bias_rad).collect();
        if scenario == Scenario::PotMiscalibration {
            let p = &config.pot_miscalibration;
            for name in &p.joints {
                if let Some(k) = model.joint_index(name) {
                    gain[k] *= 1.0 + p.gain_error;
                    bias[k] += p.bias_rad;
                }
            }
        }
        let arm_start = n.saturating_sub(config.arm_joints);
        let compliance = (0..n)
            .map(|k| {
                if k >= arm_start {
                    config.arm_compliance_rad_per_nm
                } else {
                    config.body_compliance_rad_per_nm
                }
            })
            .collect();
        let lower: Vec<f64> = model.joints().iter().map(|j| j.lower - HARD_STOP_MARGIN).collect();
        let upper: Vec<f64> = model.joints().iter().map(|j| j.upper + HARD_STOP_MARGIN).collect();
        // Start where the sensors read the reference pose.
        let pos: Vec<f64> = (0..n).map(|k| (model.reference()[k] - bias[k]) / gain[k]).collect();
        Plant {
            truth,
            offsets,
            gain,
            bias,
            lower,
            upper,
            target: model.reference().to_vec(),
            vel: vec![0.0; n],
            pos,
            omega: 2.0 * std::f64::consts::PI * config.servo_bandwidth_hz,
            zeta: config.servo_damping,
            servo_dt_s: 1.0 / config.servo_rate_hz,
            masses: config.masses(n),
            compliance,
            compliance_variation: config.compliance_variation,
            compliance_correlation_s: config.compliance_correlation_s,
            pressure: 0.0,
            joint_noise: config.joint_noise_rad,
            noise: Rng::derive(seed, "sim/joint-noise"),
            pressure_rng: Rng::derive(seed, "sim/pressure"),
        }
    }

    /// The hidden joint errors (for [`super::hidden_joint_errors`]).
    pub(super) fn joint_errors(&self) -> JointErrors {
        JointErrors {
            offsets: self.offsets.clone(),
            gains: self.gain.clone(),
            biases: self.bias.clone(),
        }
    }

    pub fn set_target(&mut self, target: &[f64]) {
        self.target.copy_from_slice(target);
    }

    /// Holds where the sensors say the joints are now.
    pub fn hold(&mut self) {
        for k in 0..self.pos.len() {
            self.target[k] = self.gain[k] * self.pos[k] + self.bias[k];
        }
    }

    /// One step of the joint-level servo (semi-implicit Euler).
    pub fn step(&mut self) {
        let dt = self.servo_dt_s;
        let w2 = self.omega * self.omega;
        for k in 0..self.pos.len() {
            let sensed = self.gain[k] * self.pos[k] + self.bias[k];
            let acc = w2 * (self.target[k] - sensed) - 2.0 * self.zeta * self.omega * self.vel[k];
            self.vel[k] += acc * dt;
            self.pos[k] += self.vel[k] * dt;
            if self.pos[k] < self.lower[k] || self.pos[k] > self.upper[k] {
                self.pos[k] = self.pos[k].clamp(self.lower[k], self.upper[k]);
                self.vel[k] = 0.0;
            }
        }
        // Exact discretisation of a unit-variance OU process.
        let decay = (-dt / self.compliance_correlation_s).exp();
        self.pressure = decay * self.pressure + (1.0 - decay * decay).sqrt() * self.pressure_rng.normal();
    }

    /// What the joint sensors report (with noise).
    pub fn measure(&mut self) -> Vec<f64> {
        (0..self.pos.len())
            .map(|k| self.gain[k] * self.pos[k] + self.bias[k] + self.noise.normal() * self.joint_noise)
            .collect()
    }

    /// The true tool pose, including gravity deflection of every joint.
    pub fn tool_pose(&self) -> Pose {
        let q: Vec<f64> = self.pos.iter().zip(&self.offsets).map(|(p, o)| p + o).collect();
        let (frames, tool) = self.truth.joint_frames(&q);
        // Mass of joint k's link sits at the next joint's origin (or the tool).
        let points: Vec<(Vector3<f64>, f64)> = frames
            .iter()
            .enumerate()
            .map(|(i, &(k, _, _))| {
                let at = frames.get(i + 1).map(|f| f.1).unwrap_or(tool.translation.vector);
                (at, self.masses[k])
            })
            .collect();
        let scale = 1.0 + self.compliance_variation * self.pressure;
        let mut deflected = q;
        for (i, &(k, origin, axis)) in frames.iter().enumerate() {
            let torque: f64 = points[i..]
                .iter()
                .map(|(p, m)| axis.dot(&(p - origin).cross(&Vector3::new(0.0, 0.0, -m * GRAVITY_M_S2))))
                .sum();
            deflected[k] += self.compliance[k] * scale * torque;
        }
        self.truth.forward(&deflected)
    }
}
