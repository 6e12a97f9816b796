//! Pure learning logic for task-space iterative learning control.
//!
//! Nothing in this crate performs I/O, spawns threads or reads a clock: every
//! input arrives as a value and every outcome leaves as one. The adapters
//! (config files, robot link, motion capture, recording, HTTP) live in the
//! `ilc-console` crate and call into this one.
//!
//! - [`kinematics`]: the robot model (URDF chain), forward kinematics, the
//!   geometric Jacobian and the one pose-error definition used everywhere.
//! - [`ik`]: the optimisation-based inverse kinematics of the paper's §III-C,
//!   solved as a sequence of Clarabel QPs.

pub mod calibration;
pub mod filter;
pub mod ik;
pub mod ilc;
pub mod kinematics;
pub mod markers;
pub mod random;
pub mod registration;
pub mod tasks;

pub use nalgebra;
