//! Every magnitude of the simulated robot, with defaults chosen so that an
//! unlearned trial errs by what the paper reports (e_norm of a few 10⁻²).

use serde::Deserialize;

/// Which errors the simulated robot has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// The errors left after calibration (§IV-B e).
    Identified,
    /// Plus potentiometer gain and bias errors on three joints (§IV-B f).
    PotMiscalibration,
}

impl Scenario {
    pub fn as_str(self) -> &'static str {
        match self {
            Scenario::Identified => "identified",
            Scenario::PotMiscalibration => "pot-miscalibration",
        }
    }
}

/// `[simulation.pot_miscalibration]`: the paper's §IV-B f.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PotMiscalibration {
    pub joints: Vec<String>,
    /// Relative sensor gain error (0.10 = the sensor reads 10 % too much).
    pub gain_error: f64,
    /// Sensor bias error (rad).
    pub bias_rad: f64,
}

impl Default for PotMiscalibration {
    fn default() -> Self {
        PotMiscalibration {
            joints: vec![
                "j07_torso_pitch".into(),
                "j20_r_shoulder_flex".into(),
                "j23_r_elbow".into(),
            ],
            gain_error: 0.10,
            // 10 % of a typical 0.2 rad excursion of these joints in the tasks.
            bias_rad: 0.01,
        }
    }
}

/// `[simulation.mocap]`: an OptiTrack-like system tracking three markers on the tool.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct MocapSimConfig {
    pub rate_hz: f64,
    /// Delay from capture to delivery (s); frames carry their capture time.
    pub latency_s: f64,
    /// Per-axis marker position noise, 1σ (m).
    pub marker_noise_m: f64,
    /// Marker positions in the tool frame (m); a scalene triangle so labels are unambiguous.
    pub markers_in_tool_m: Vec<[f64; 3]>,
    /// Probability that a frame starts an occlusion of one marker (0 = off).
    pub dropout_probability: f64,
    /// Frames an occlusion lasts.
    pub dropout_frames: u32,
}

impl Default for MocapSimConfig {
    fn default() -> Self {
        MocapSimConfig {
            rate_hz: 100.0,
            latency_s: 0.006,
            marker_noise_m: 5e-5,
            markers_in_tool_m: vec![[0.0, 0.06, 0.02], [0.04, -0.04, 0.02], [-0.05, -0.03, 0.02]],
            dropout_probability: 0.0,
            dropout_frames: 6,
        }
    }
}

/// `[simulation]`: the plant's hidden truth.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// 1σ error of every link translation, per axis (m).
    pub link_length_error_m: f64,
    /// 1σ tilt of every joint frame (rad): misaligned axes.
    pub axis_misalignment_rad: f64,
    /// 1σ joint zero offset (rad).
    pub joint_offset_rad: f64,
    /// 1σ residual sensor gain error after calibration (relative).
    pub pot_gain_error: f64,
    /// 1σ residual sensor bias after calibration (rad).
    pub pot_bias_rad: f64,
    /// 1σ joint measurement noise (rad).
    pub joint_noise_rad: f64,
    /// Low-level position servo: loop rate, bandwidth and damping.
    pub servo_rate_hz: f64,
    pub servo_bandwidth_hz: f64,
    pub servo_damping: f64,
    /// Mass lumped at the far end of each controlled joint's link, config
    /// order (kg); empty = the humanoid defaults scaled to the joint count.
    pub link_masses_kg: Vec<f64>,
    /// Joint compliance under gravity torque (rad/Nm) for body and arm joints.
    /// Arm joints are the last `arm_joints` in config order.
    pub body_compliance_rad_per_nm: f64,
    pub arm_compliance_rad_per_nm: f64,
    pub arm_joints: usize,
    /// Slow, non-repeatable variation of compliance (hydraulic supply
    /// pressure): relative 1σ and correlation time (s).
    pub compliance_variation: f64,
    pub compliance_correlation_s: f64,
    pub mocap: MocapSimConfig,
    pub pot_miscalibration: PotMiscalibration,
    /// What the hand carries (kg): set from the task (a brush, a full glass).
    pub payload_kg: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            link_length_error_m: 0.003,
            axis_misalignment_rad: 0.008,
            joint_offset_rad: 0.02,
            pot_gain_error: 0.005,
            pot_bias_rad: 0.003,
            joint_noise_rad: 2e-4,
            servo_rate_hz: 1000.0,
            servo_bandwidth_hz: 6.0,
            servo_damping: 0.9,
            link_masses_kg: Vec::new(),
            body_compliance_rad_per_nm: 2e-4,
            arm_compliance_rad_per_nm: 1.5e-3,
            arm_joints: 8,
            compliance_variation: 0.06,
            compliance_correlation_s: 3.0,
            mocap: MocapSimConfig::default(),
            pot_miscalibration: PotMiscalibration::default(),
            payload_kg: 0.0,
        }
    }
}

impl SimConfig {
    /// Masses per controlled joint: the configured list, or the humanoid's
    /// (torso 18 kg at the chest, upper arm 2 kg at the elbow, forearm 1.5 kg
    /// at the wrist, hand and tool 0.8 kg) when the joint count matches.
    /// The payload is added at the tool.
    pub fn masses(&self, dof: usize) -> Vec<f64> {
        let mut m = if !self.link_masses_kg.is_empty() {
            self.link_masses_kg.clone()
        } else if dof == 15 {
            vec![
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 18.0, 1.0, 0.0, 0.0, 2.0, 0.0, 1.5, 0.0, 0.8,
            ]
        } else {
            let mut m = vec![0.0; dof];
            if let Some(last) = m.last_mut() {
                *last = 1.0;
            }
            m
        };
        if let Some(last) = m.last_mut() {
            *last += self.payload_kg;
        }
        m
    }
}
