//! The control lease: the one operator whose commands the console obeys.
//! Its lock guards one small value and is never held across I/O.

use std::sync::Mutex;

use super::tokens::{Principal, Role};

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LeaseError {
    #[error("viewers are read-only; this needs an operator token")]
    NotOperator,
    #[error("{holder} holds control; take control first")]
    HeldBy { holder: String },
    #[error("nobody holds control; take control first")]
    Vacant,
}

#[derive(Debug, Default)]
pub struct ControlLease {
    holder: Mutex<Option<Principal>>,
}

impl ControlLease {
    fn holder_guard(&self) -> std::sync::MutexGuard<'_, Option<Principal>> {
        // The value stays consistent even if a holder of the lock panicked.
        self.holder.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn require_operator(p: &Principal) -> Result<(), LeaseError> {
        if p.role == Role::Operator {
            Ok(())
        } else {
            Err(LeaseError::NotOperator)
        }
    }

    /// The caller must be an operator holding control.
    pub fn require(&self, p: &Principal) -> Result<(), LeaseError> {
        Self::require_operator(p)?;
        match &*self.holder_guard() {
            Some(h) if h.name == p.name => Ok(()),
            Some(h) => Err(LeaseError::HeldBy { holder: h.name.clone() }),
            None => Err(LeaseError::Vacant),
        }
    }

    pub fn take(&self, p: &Principal) -> Result<(), LeaseError> {
        Self::require_operator(p)?;
        let mut h = self.holder_guard();
        if let Some(holder) = &*h
            && holder.name != p.name
        {
            return Err(LeaseError::HeldBy {
                holder: holder.name.clone(),
            });
        }
        *h = Some(p.clone());
        Ok(())
    }

    pub fn release(&self, p: &Principal) -> Result<(), LeaseError> {
        self.require(p)?;
        *self.holder_guard() = None;
        Ok(())
    }

    pub fn holder(&self) -> Option<String> {
        self.holder_guard().as_ref().map(|p| p.name.clone())
    }
}
