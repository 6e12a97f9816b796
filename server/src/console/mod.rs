//! The operator console's application state: who may do what, the learning
//! sessions, the robot hardware and the event stream. The HTTP layer
//! (`crate::http`) is a thin adapter over this.

mod auth;
mod events;
mod hardware;
mod manager;
mod manifest;
mod preview;

pub use auth::{Principal, Role, TokenStore, generate_token, sha256_hex};
pub use events::{Event, EventBus};
pub use hardware::{Hardware, HardwareStatus, Pacing};
pub use manager::{Console, ConsoleError, ConsoleOptions, CreateSession, SessionView, SettingsPatch, TrialView};
pub use manifest::{TaskSpec, TrialMeta};
pub use preview::Preview;
