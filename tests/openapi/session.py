"""A whole session through the Python client generated from the console's
OpenAPI document (tests/openapi/run.sh generates it, unedited): take
control, create a session, plan, approve with the plan's id, wait for the
trial, read the typed session view and its trials, download a plot, the
report and the trial's recording. Exits non-zero on the first mismatch."""

import sys
import time

from ilc_console_client import AuthenticatedClient
from ilc_console_client.api.control import take_control
from ilc_console_client.api.plots import render_session_plot
from ilc_console_client.api.reports import get_session_report
from ilc_console_client.api.sessions import create_session, get_session
from ilc_console_client.api.trials import approve_plan, download_trial_recording, list_trials, plan_trial
from ilc_console_client.models import (
    ApproveBody,
    ApprovedBody,
    CreateSession,
    Outcome,
    PlotFile,
    Preview,
    SessionState,
    SessionView,
    TaskName,
    TrialMeta,
)
from ilc_console_client.types import File

base, token = sys.argv[1], sys.argv[2]
client = AuthenticatedClient(base_url=base, token=token, timeout=120.0)


def check(what, ok):
    if not ok:
        sys.exit(f"FAILED: {what}")
    print(f"ok - {what}")


r = take_control.sync_detailed(client=client)
check(f"control taken ({r.status_code})", r.status_code == 200)
session = create_session.sync(client=client, body=CreateSession(task=TaskName.GLASS, gamma=0.5))
check("a session created, typed", isinstance(session, SessionView) and session.state == SessionState.READY)
preview = plan_trial.sync(session.id, client=client)
check("trial 1 planned, with its plan id", isinstance(preview, Preview) and len(preview.plan_id) == 64)
approved = approve_plan.sync_detailed(session.id, client=client, body=ApproveBody(plan_id=preview.plan_id))
check(f"the plan approved by its id ({approved.status_code})", approved.status_code == 202 and isinstance(approved.parsed, ApprovedBody))
deadline = time.monotonic() + 120
while True:
    view = get_session.sync(session.id, client=client)
    check_view = isinstance(view, SessionView)
    if check_view and view.trials and view.state != SessionState.EXECUTING:
        break
    if time.monotonic() > deadline:
        sys.exit(f"FAILED: trial 1 did not finish: {view}")
    time.sleep(0.1)
check("the session view is typed, the executing trial gone", view.executing is None)
trials = list_trials.sync(session.id, client=client)
check("the trials are typed", isinstance(trials, list) and all(isinstance(t, TrialMeta) for t in trials))
t = trials[0]
check(f"trial 1 completed with an e_norm ({t.outcome}, {t.e_norm})", t.outcome == Outcome.COMPLETED and t.e_norm > 0)
check("the trial names its plan", t.plan_id == preview.plan_id)
png = render_session_plot.sync(session.id, PlotFile.CONVERGENCE_PNG, client=client, width=640, height=360)
check("a plot, as a file of PNG bytes", isinstance(png, File) and png.payload.read(8) == b"\x89PNG\r\n\x1a\n")
report = get_session_report.sync(session.id, client=client)
check("the report", isinstance(report, str) and "<html" in report[:200].lower() and "glass" in report)
mcap = download_trial_recording.sync(session.id, 1, client=client)
check("the trial's recording, as MCAP bytes", isinstance(mcap, File) and mcap.payload.read(8) == b"\x89MCAP0\r\n")
print("the generated client ran the session")
