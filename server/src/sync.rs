//! Locks that survive a panic elsewhere: a thread that panicked while
//! holding a mutex leaves data that is still consistent for every use here
//! (each critical section is a copy, an insert or a swap), and the console
//! must keep serving the e-stop and its record rather than cascade the panic.

use std::sync::{Mutex, MutexGuard};

/// `m`'s guard, poisoned or not.
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}
