//! Why a trial is asked to stop from outside it: the operator, the e-stop,
//! a shutdown. The interlock stores these as codes in an atomic.

/// Why a trial is asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopRequest {
    EmergencyStop,
    OperatorAbort,
    Shutdown,
}

impl StopRequest {
    pub fn code(self) -> u8 {
        match self {
            StopRequest::EmergencyStop => 1,
            StopRequest::OperatorAbort => 2,
            StopRequest::Shutdown => 3,
        }
    }
    pub fn from_code(c: u8) -> Option<StopRequest> {
        match c {
            1 => Some(StopRequest::EmergencyStop),
            2 => Some(StopRequest::OperatorAbort),
            3 => Some(StopRequest::Shutdown),
            _ => None,
        }
    }
    pub fn describe(self) -> &'static str {
        match self {
            StopRequest::EmergencyStop => "emergency stop",
            StopRequest::OperatorAbort => "aborted by the operator",
            StopRequest::Shutdown => "the console is shutting down",
        }
    }
}

impl std::fmt::Display for StopRequest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.describe())
    }
}
