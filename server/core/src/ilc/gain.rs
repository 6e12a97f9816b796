//! The learning gain Γ = diag(γ₁..γ₆).

/// Γ's diagonal: x, y, z position, then x, y, z rotation. Each 0 < γ ≤ 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gain([f64; 6]);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainError {
    #[error("gain γ{index} = {value} is out of range: each γ must satisfy 0 < γ ≤ 1")]
    OutOfRange { index: usize, value: f64 },
    #[error("give one gain or six (x, y, z, rx, ry, rz), not {0}")]
    Count(usize),
    #[error("`{0}` is not a number")]
    NotANumber(String),
}

impl Gain {
    pub fn new(values: [f64; 6]) -> Result<Gain, GainError> {
        for (i, &v) in values.iter().enumerate() {
            if !(v > 0.0 && v <= 1.0) {
                return Err(GainError::OutOfRange { index: i + 1, value: v });
            }
        }
        Ok(Gain(values))
    }
    pub fn uniform(value: f64) -> Result<Gain, GainError> {
        Gain::new([value; 6])
    }
    /// One value (Γ = γI) or six.
    pub fn from_slice(values: &[f64]) -> Result<Gain, GainError> {
        match values {
            [v] => Gain::uniform(*v),
            [a, b, c, d, e, f] => Gain::new([*a, *b, *c, *d, *e, *f]),
            other => Err(GainError::Count(other.len())),
        }
    }
    pub fn values(&self) -> [f64; 6] {
        self.0
    }
}

/// `"0.3"` (Γ = 0.3·I) or six comma-separated values, as the command line
/// and config files write a gain.
impl std::str::FromStr for Gain {
    type Err = GainError;
    fn from_str(text: &str) -> Result<Gain, GainError> {
        let values = text
            .split(',')
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| GainError::NotANumber(v.trim().to_string()))
            })
            .collect::<Result<Vec<f64>, GainError>>()?;
        Gain::from_slice(&values)
    }
}
