"""One job through the generated Python client, as a notebook user runs it.

Run by tests/clients/run.sh against a real server:
    python drive_job.py BASE_URL NAME PASSWORD

Logs in with the name and password (the session cookie), makes an API token with
it, and with the token: submits a virtual gantry run of the paper's
pole-placement gains, waits for it to end, reads its result and its recording
(CSV and sidecar), and checks what a student would look at.
"""

import csv
import importlib
import io
import json
import pkgutil
import sys
import time
import typing

import cartpole_lab_client.api
from cartpole_lab_client import AuthenticatedClient, Client
from cartpole_lab_client.models import LoginRequest, TokenRequest


def endpoint(operation_id):
    """The generated module of an operation. The generator groups them in packages
    named after the document's tags (`api/<tag>/<operation_id>.py`); a notebook
    imports it from its package, the test finds it by its operationId alone."""
    api = cartpole_lab_client.api
    for tag in pkgutil.iter_modules(api.__path__):
        try:
            return importlib.import_module(f"{api.__name__}.{tag.name}.{operation_id}")
        except ModuleNotFoundError:
            continue
    raise SystemExit(f"drive_job: the generated client has no operation {operation_id}")


login, create_token, me = endpoint("login"), endpoint("create_token"), endpoint("me")
jobs_submit, jobs_get = endpoint("jobs_submit"), endpoint("jobs_get")
recording_csv, recording_json = endpoint("recording_csv"), endpoint("recording_json")

# The paper's gantry pole-placement gains (shared/spec/paper-reference.md).
K_GANTRY = [134.67, 45.15, -55.60, 4.09, -146.18]
DURATION_S = 4.0
SAMPLE_RATE_HZ = 2000


def data(resp):
    """The answer's JSON: the parsed model where the document types the answer."""
    if hasattr(resp.parsed, "to_dict"):
        return resp.parsed.to_dict()
    return json.loads(resp.content)


def body_model(endpoint):
    """The request-body model an endpoint takes (its name follows the document)."""
    return typing.get_type_hints(endpoint.sync_detailed)["body"]


def check(cond, what):
    if not cond:
        raise SystemExit(f"drive_job: {what}")


def main(base, name, password):
    # Log in (cookie session) and make a token for the notebook.
    anon = Client(base_url=base, raise_on_unexpected_status=True)
    r = login.sync_detailed(client=anon, body=LoginRequest(name=name, password=password))
    check(r.status_code == 200, f"login answered {r.status_code}: {r.content!r}")
    cookie = r.headers["set-cookie"].split(";")[0]
    session = Client(base_url=base, headers={"Cookie": cookie, "Origin": base})
    r = create_token.sync_detailed(client=session, body=TokenRequest.from_dict({"label": "notebook"}))
    check(r.status_code == 201, f"POST /api/tokens answered {r.status_code}: {r.content!r}")
    token = data(r)["token"]

    client = AuthenticatedClient(base_url=base, token=token, raise_on_unexpected_status=True)
    who = data(me.sync_detailed(client=client))
    check(who["name"] == name, f"the token is {who['name']}'s, not {name}'s")

    spec = {
        "target": "virtual",
        "configuration": "gantry",
        "controller": {"gains": K_GANTRY},
        "reference": {"kind": "square", "amplitude": 0.05, "period": 8},
        "duration_s": DURATION_S,
    }
    r = jobs_submit.sync_detailed(client=client, body=body_model(jobs_submit).from_dict(spec))
    check(r.status_code == 201, f"POST /api/jobs answered {r.status_code}: {r.content!r}")
    job = data(r)
    check(job["status"] in ("queued", "running", "done"), f"a new job is {job['status']}")

    # Wait for the end (a virtual run of 4 s is computed in well under a second).
    deadline = time.monotonic() + 60
    while job["status"] in ("queued", "running"):
        check(time.monotonic() < deadline, f"job {job['id']} is still {job['status']} after 60 s")
        time.sleep(0.1)
        job = data(jobs_get.sync_detailed(job["id"], client=client))
    check(job["status"] == "done", f"job {job['id']} ended {job['status']}: {job.get('error')}")
    check(job["stopped"] is None, f"the run was stopped: {job['stopped']}")
    check(job["gains"] == K_GANTRY, f"given gains came back as {job['gains']}")
    poles = job["closed_loop_poles"]
    check(len(poles) == 5 and all(p["re"] < 0 for p in poles), f"closed-loop poles {poles}")
    m = job["metrics"]
    n = int(DURATION_S * SAMPLE_RATE_HZ) + 1
    check(m["samples"] == n, f"{m['samples']} samples for {DURATION_S} s at {SAMPLE_RATE_HZ} Hz")
    # The cart follows the 5 cm square: it gets there, with some overshoot, and stays
    # inside the soft limit of 13 cm.
    check(0.045 < m["max_abs_x_m"] < 0.13, f"max |x| = {m['max_abs_x_m']} m")

    # The recording: the interchange CSV and its sidecar.
    r = recording_csv.sync_detailed(job["id"], client=client)
    check(r.status_code == 200, f"recording.csv answered {r.status_code}")
    rows = list(csv.DictReader(io.StringIO(r.content.decode())))
    check(len(rows) == n, f"the CSV has {len(rows)} rows, the metrics count {n}")
    for col in ("t", "x", "theta", "u", "r"):
        check(col in rows[0], f"the CSV has no {col} column")
    check(abs(float(rows[-1]["t"]) - DURATION_S) < 1e-9, f"the CSV ends at t = {rows[-1]['t']}")
    max_x = max(abs(float(row["x"])) for row in rows)
    check(abs(max_x - m["max_abs_x_m"]) < 1e-6, f"max |x| {max_x} in the CSV, {m['max_abs_x_m']} in the metrics")

    sidecar = data(recording_json.sync_detailed(job["id"], client=client))
    check(sidecar["configuration"] == "gantry", f"sidecar configuration {sidecar['configuration']}")
    check(sidecar["sample_rate_hz"] == SAMPLE_RATE_HZ, f"sidecar rate {sidecar['sample_rate_hz']}")
    check(sidecar["controller"]["K"] == K_GANTRY, f"sidecar K {sidecar['controller']['K']}")
    print(f"drive_job: job {job['id']} done, {len(rows)} samples, max |x| = {max_x:.4f} m")


if __name__ == "__main__":
    main(*sys.argv[1:4])
