//! Auto-approval: off by default; within operator-set bounds it approves
//! the next command itself, and a command outside the bounds still waits.

use crate::common;

use common::server::*;
use ilc_console::access::{Principal, Role};
use ilc_console::session::SessionState;

#[test]
fn auto_approval_applies_only_within_its_bounds() {
    let dir = tempfile::tempdir().unwrap();
    let console = console(dir.path());
    let op = Principal {
        name: "alice".into(),
        role: Role::Operator,
    };
    console.access.take_control(&op, None).unwrap();
    let req = serde_json::from_value(serde_json::json!({"task": "glass", "law": "paper", "auto_approve": {"max_change_rad": 0.5, "max_speed_rad_s": 3.0}})).unwrap();
    let id = console.create_session(&op, req).unwrap().id;
    // Trial 1 has no previous command to compare with: it waits for a person.
    let preview = console.plan(&op, id).unwrap();
    assert_eq!(console.sessions.view(id).unwrap().state, SessionState::PendingApproval);
    console.approve(&op, id, Some(&preview.plan_id), false).unwrap();
    console.wait_idle();
    // Trial 2 is within the bounds: approved and executed without anyone.
    console.plan(&op, id).unwrap();
    console.wait_idle();
    let s = console.sessions.view(id).unwrap();
    assert_eq!(s.trials.len(), 2);
    assert_eq!(s.trials[1].approved_by, "auto (alice)");
    // Bounds tighter than the next change: the command waits again.
    let patch =
        serde_json::from_value(serde_json::json!({"auto_approve": {"max_change_rad": 1e-9, "max_speed_rad_s": 3.0}}))
            .unwrap();
    console.update_settings(&op, id, patch).unwrap();
    console.plan(&op, id).unwrap();
    assert_eq!(console.sessions.view(id).unwrap().state, SessionState::PendingApproval);
    assert_eq!(console.sessions.view(id).unwrap().trials.len(), 2);
    // And it is off by default.
    let req = serde_json::from_value(serde_json::json!({"task": "glass"})).unwrap();
    assert!(
        console
            .create_session(&op, req)
            .unwrap()
            .settings
            .auto_approve
            .is_none()
    );
}
