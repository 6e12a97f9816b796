"""A check beside schemathesis' own: on the operations whose rules no schema
can state (schemathesis.toml), a refusal must be one of the refusals the
file allows, by status and by what its message names. Loaded by run.sh
through SCHEMATHESIS_HOOKS."""

import schemathesis

# operation -> status -> fragments, one of which the error message holds
# (compared without case).
ALLOWED = {
    # Cross-field rules on a custom task and the filter: unit quaternions,
    # increasing times, a cutoff of at least one cycle per trial, `points`
    # for custom tasks only. The message names the field.
    "POST /api/sessions": {422: ["points:", "filter_cutoff_hz:", "filter_enabled:"]},
    # The same cutoff and padding rules on a settings change (they depend on
    # the session's task); a change only between trials.
    "PATCH /api/sessions/{id}/settings": {422: ["filter_cutoff_hz:", "filter_enabled:"]},
    # Settings × seeds at most 200 sessions; one sweep at a time.
    "POST /api/sweeps": {422: ["seeds:"], 409: ["a sweep is running"]},
    # An HTTP test client cannot make a WebSocket upgrade.
    "GET /api/ws": {400: ["upgrade", "websocket", "header"], 426: [""]},
    "GET /foxglove": {400: ["upgrade", "websocket", "header"], 426: [""]},
}


def schema_valid(case):
    """Whether schemathesis generated `case` to fit the schema."""
    meta = getattr(case, "meta", None)
    mode = getattr(getattr(meta, "generation", None), "mode", None)
    return mode is not None and "positive" in str(mode).lower()


@schemathesis.check
def refusals_are_the_allowed_ones(ctx, response, case):
    if not schema_valid(case):
        return None
    allowed = ALLOWED.get(case.operation.label, {}).get(response.status_code)
    if allowed is None:
        return None
    try:
        message = response.json()["error"]["message"]
    except Exception:
        message = response.text
    assert any(f.lower() in message.lower() for f in allowed), (
        f"{case.operation.label} answered {response.status_code} with {message!r}; "
        f"the allowed refusals name one of {allowed}"
    )
    return None
