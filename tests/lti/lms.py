"""A small LMS for the lab's LTI 1.3 tests, built on the `lti1p3platform` package
(an LTI 1.3 Advantage platform implementation this project did not write), served
by FastAPI and uvicorn.

It does what an LMS does for a tool: the third-party login initiation, the OIDC
authorisation answer with a signed id_token (resource link or deep-linking
request), the platform's JWKS, the OAuth 2 token endpoint (client credentials with
a JWT assertion checked against the tool's JWKS), the AGS line items and score
service, the NRPS membership service, and the deep-linking return (the tool's
signed response checked by the package). A course page frames the tool in an
iframe, as an LMS does.

Test knobs (JSON under /admin): take the services down and up, set a course's
roster, read the scores and content items received. `mode=` on /launch makes the
id_token wrong in one way (bad signature, wrong iss or aud, expired, unknown
deployment, no role, unknown role) to check the tool refuses it.

    python lms.py --tool http://127.0.0.1:8080 [--port 0]

prints `listening on http://localhost:PORT` once it accepts connections.
"""

import argparse
import html
import json
import socket
import sys
import threading
import uuid

import jwt
import uvicorn
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from lti1p3platform.ltiplatform import LTI1P3PlatformConfAbstract
from lti1p3platform.membership import Context
from lti1p3platform.message_launch import LTIAdvantageMessageLaunchAbstract
from lti1p3platform.oidc_login import OIDCLoginAbstract
from lti1p3platform.registration import Registration
from lti1p3platform.request import Request as LtiRequest
from lti1p3platform.score import UpdateScoreStatus
from lti1p3platform.service_connector import (
    AssignmentsGradesService,
    NamesRoleProvisioningService,
)
from lti1p3platform.exceptions import LtiException

CLIENT_ID = "cartpole-lab"
DEPLOYMENT_ID = "deployment-1"
ROLE_URIS = {
    "Learner": "http://purl.imsglobal.org/vocab/lis/v2/membership#Learner",
    "Instructor": "http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor",
}


def pem_key():
    k = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    private = k.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    ).decode()
    public = (
        k.public_key()
        .public_bytes(serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo)
        .decode()
    )
    return private, public


class State:
    """Everything the LMS holds, in memory (a test's LMS lives one test long)."""

    def __init__(self, base, tool):
        self.base, self.tool = base, tool
        self.private, self.public = pem_key()
        self.other_private, _ = pem_key()  # signs the "bad signature" launches
        self.lock = threading.Lock()
        self.launches = {}  # lti_message_hint -> what to launch
        self.lineitems = {}  # id -> line item
        self.scores = []  # scores received (accepted)
        self.refused_while_down = 0  # service calls answered 503
        self.items = []  # deep-linking content items accepted
        self.rosters = {}  # context id -> members
        self.down = False


S: State = None  # set in main()


def registration():
    r = Registration()
    r.set_iss(S.base).set_client_id(CLIENT_ID).set_deployment_id(DEPLOYMENT_ID)
    r.set_oidc_login_url(f"{S.tool}/lti/login").set_launch_url(f"{S.tool}/lti/launch")
    r.set_deeplink_launch_url(f"{S.tool}/lti/launch")
    r.set_platform_private_key(S.private).set_platform_public_key(S.public)
    r.set_tool_key_set_url(f"{S.tool}/lti/jwks")
    return r


class Platform(LTI1P3PlatformConfAbstract):
    def init_platform_config(self, **kwargs):
        pass

    def get_registration_by_params(self, **kwargs):
        return registration()


def platform():
    p = Platform()
    p.get_registration()
    return p


class Login(OIDCLoginAbstract):
    def set_lti_message_hint(self, **kwargs):
        self._lti_message_hint = kwargs["hint"]

    def get_redirect(self, url):
        return RedirectResponse(url, status_code=302)


class Launch(LTIAdvantageMessageLaunchAbstract):
    """The launch the hint names; `mode` spoils one part of it."""

    def __init__(self, params, plat):
        super().__init__(None, plat)
        self.params = params

    def get_preflight_response(self):
        return self.params

    def prepare_launch(self, preflight_response):
        spec = S.launches.get(preflight_response.get("lti_message_hint", ""))
        if spec is None:
            raise LtiException("unknown lti_message_hint")
        self.spec = spec
        user = spec["user"]
        roles = {
            "no_role": [],
            "unknown_role": ["http://purl.imsglobal.org/vocab/lis/v2/membership#Janitor"],
        }.get(spec["mode"], [ROLE_URIS.get(spec["role"], spec["role"])])
        self.set_user_data(f"sub-{user}", roles, full_name=user.capitalize(), email_address=f"{user}@lms.test")
        ctx = spec["context"]
        self.set_launch_context_claim(ctx, context_title=f"Control engineering ({ctx})", context_label=ctx)
        self.set_nrps(f"{S.base}/nrps/{ctx}/memberships")
        if spec["deep_link"]:
            self.set_dl(f"{S.base}/deeplink/return", title="Add a lab item", extra_data={"ctx": ctx})
            return
        self.set_resource_link_claim(spec["link"], title="Lab link")
        if spec["custom"]:
            self.set_custom_parameters_claim(spec["custom"])
        self.set_ags(f"{S.base}/ags/{ctx}/lineitems", spec.get("lineitem"), True, True, True)
        if spec["mode"] == "expired":
            self.set_id_token_expiration(-600)

    def get_launch_message(self, include_extra_claims=True):
        m = super().get_launch_message(include_extra_claims)
        mode = self.spec["mode"]
        if mode == "wrong_iss":
            m["iss"] = "https://another-lms.example"
        elif mode == "wrong_aud":
            m["aud"] = m["azp"] = "another-tool"
        elif mode == "unknown_deployment":
            m["https://purl.imsglobal.org/spec/lti/claim/deployment_id"] = "deployment-unknown"
        return m

    def generate_launch_request(self):
        data = super().generate_launch_request()
        if self.spec["mode"] == "bad_signature":
            # The same claims and kid, signed by a key that is not the platform's.
            body = jwt.decode(data["id_token"], options={"verify_signature": False})
            data["id_token"] = Registration.encode_and_sign(
                body, S.other_private, headers={"kid": registration().get_kid()}
            )
        return data

    def render_launch_form(self, launch_data, **kwargs):
        return HTMLResponse(autopost(launch_data["launch_url"], {"id_token": launch_data["id_token"], "state": launch_data["state"]}))


def autopost(action, fields):
    inputs = "".join(
        f'<input type="hidden" name="{html.escape(k)}" value="{html.escape(v)}">' for k, v in fields.items()
    )
    return (
        f'<!doctype html><html><body><form id="lms-autopost" method="post" action="{html.escape(action)}">'
        f"{inputs}</form><script>document.getElementById('lms-autopost').submit()</script></body></html>"
    )


class Req(LtiRequest):
    def build_metadata(self, r):
        return r


def lti_request(request: Request, body: bytes):
    try:
        js = json.loads(body) if body else None
    except ValueError:
        js = None
    return Req(
        {
            "method": request.method,
            "form_data": {},
            "get_data": dict(request.query_params),
            "headers": request.headers,
            "content_type": request.headers.get("content-type"),
            "path": request.url.path,
            "json": js,
        }
    )


def answer(resp):
    body = resp.result if resp.result is not None else {"message": resp.message}
    return JSONResponse(body, status_code=resp.code, media_type=resp.media_type)


class Ags(AssignmentsGradesService):
    def find_lineitems(self, page=1, limit=None, line_item_id=None, resource_link_id=None, resource_id=None, tag=None):
        items = [i for i in S.lineitems.values() if resource_id in (None, i.get("resourceId"))]
        return {"content": items, "has_next": False, "next": None}

    def find_lineitem(self, line_item_id):
        return S.lineitems[line_item_id]

    def create_lineitem(self, creation_data):
        return new_lineitem(self.ags.lineitems_url, creation_data)

    def update_lineitem(self, update_data):
        S.lineitems[update_data["id"]].update(update_data)
        return S.lineitems[update_data["id"]]

    def delete_lineitem(self, line_item_id):
        S.lineitems.pop(line_item_id, None)

    def update_score(self, line_item_id, score):
        with S.lock:
            S.scores.append(dict(score, lineitem=line_item_id))
        return UpdateScoreStatus.SUCCESS

    def get_results(self, line_item_id, page=1, limit=None, user_id=None):
        return {"content": [], "has_next": False, "next": None}


def new_lineitem(lineitems_url, data):
    with S.lock:
        n = str(len(S.lineitems) + 1)
        item = dict(data, id=f"{lineitems_url}/{n}")
        S.lineitems[n] = item
    return item


class Nrps(NamesRoleProvisioningService):
    def __init__(self, request, plat, url, ctx):
        super().__init__(request, plat, url)
        self.ctx = ctx

    def get_member_data_page(self, page=1, limit=None, role=None, since=None):
        return {"content": [dict(m) for m in S.rosters.get(self.ctx, [])], "has_next": False, "next": None}

    def get_context_by_id(self):
        return Context(id=self.ctx, label=self.ctx, title=f"Control engineering ({self.ctx})")


def refuse_if_down():
    """True (and counted) while the services are down."""
    with S.lock:
        if S.down:
            S.refused_while_down += 1
        return S.down


app = FastAPI()


@app.get("/launch")
def launch(request: Request):
    """Start a launch: `user`, `role` (Learner, Instructor), `context`, `link`,
    `item` (a deep-linked item's number), `deep_link=1`, `mode`."""
    q = request.query_params
    spec = {
        "user": q.get("user", "alice"),
        "role": q.get("role", "Learner"),
        "context": q.get("context", "course-1"),
        "link": q.get("link", "link-1"),
        "deep_link": q.get("deep_link") == "1",
        "mode": q.get("mode", "ok"),
        "custom": {},
        "lineitem": None,
    }
    if q.get("item"):
        item = S.items[int(q["item"]) - 1]
        spec["custom"] = item.get("custom", {})
        spec["lineitem"] = item.get("lms_lineitem")
        spec["link"] = item["lms_link"]
    hint = uuid.uuid4().hex
    S.launches[hint] = spec
    login = Login(None, platform())
    login.set_lti_message_hint(hint=hint)
    return login.initiate_login(f"sub-{spec['user']}")


@app.get("/authorize")
def authorize(request: Request):
    params = dict(request.query_params)
    if params.get("redirect_uri") != f"{S.tool}/lti/launch":
        return JSONResponse({"error": "invalid_request", "reason": "redirect_uri is not registered"}, 400)
    if params.get("response_type") != "id_token" or params.get("scope") != "openid":
        return JSONResponse({"error": "invalid_request", "reason": "not an OIDC id_token request"}, 400)
    try:
        return Launch(params, platform()).lti_launch()
    except Exception as e:  # a refused preflight: the tool's request was wrong
        return JSONResponse({"error": "invalid_request", "reason": repr(e)}, 400)


@app.get("/jwks")
def jwks():
    return platform().get_jwks()


@app.post("/token")
async def token(request: Request):
    if refuse_if_down():
        return JSONResponse({"error": "temporarily_unavailable"}, 503)
    form = dict(await request.form())
    try:
        return platform().get_access_token(form)
    except Exception as e:
        return JSONResponse({"error": "invalid_grant", "reason": repr(e)}, 400)


@app.api_route("/ags/{ctx}/lineitems", methods=["GET", "POST"])
async def lineitems(ctx: str, request: Request):
    req = lti_request(request, await request.body())
    svc = Ags(req, platform(), f"{S.base}/ags/{ctx}/lineitems")
    f = svc.handle_get_lineitems if request.method == "GET" else svc.handle_create_lineitem
    return answer(svc.handle_resp(f))


@app.post("/ags/{ctx}/lineitems/{n}/scores")
async def scores(ctx: str, n: str, request: Request):
    if refuse_if_down():
        return JSONResponse({"error": "service unavailable"}, 503)
    req = lti_request(request, await request.body())
    svc = Ags(req, platform(), f"{S.base}/ags/{ctx}/lineitems", f"{S.base}/ags/{ctx}/lineitems/{n}")
    return answer(svc.handle_resp(svc.handle_update_score, line_item_id=n))


@app.get("/nrps/{ctx}/memberships")
async def memberships(ctx: str, request: Request):
    if refuse_if_down():
        return JSONResponse({"error": "service unavailable"}, 503)
    req = lti_request(request, b"")
    svc = Nrps(req, platform(), f"{S.base}/nrps/{ctx}/memberships", ctx)
    return answer(svc.handle_resp(svc.handle_get_members))


@app.post("/deeplink/return")
async def deeplink_return(request: Request):
    form = dict(await request.form())
    try:
        items = platform().validate_deeplinking_resp({"JWT": form.get("JWT", "")})
    except Exception as e:
        return HTMLResponse(f'<p id="lms-refused">refused: {html.escape(repr(e))}</p>', 400)
    added = []
    for it in items:
        it = dict(it)
        with S.lock:
            it["lms_link"] = f"link-{len(S.items) + 1}"
        if it.get("lineItem"):
            li = new_lineitem(f"{S.base}/ags/course-1/lineitems", dict(it["lineItem"], resourceLinkId=it["lms_link"]))
            it["lms_lineitem"] = li["id"]
        with S.lock:
            S.items.append(it)
            added.append((len(S.items), it.get("title", "")))
    rows = "".join(f'<li data-item="{n}">{html.escape(t)}</li>' for n, t in added)
    return HTMLResponse(f'<h1 id="lms-added">Added to the course</h1><ul>{rows}</ul>')


@app.get("/course")
def course(request: Request):
    """The course page: the tool in an iframe, launched with this page's query."""
    src = "/launch?" + str(request.query_params)
    return HTMLResponse(
        "<!doctype html><html><head><title>LMS course</title></head><body>"
        "<h1>Control engineering (LMS)</h1>"
        f'<iframe id="tool" title="Cart-pendulum lab" src="{html.escape(src)}" '
        'style="width: 1200px; height: 800px" allow="fullscreen"></iframe></body></html>'
    )


@app.post("/admin/down")
def admin_down(on: int = 1):
    S.down = bool(on)
    return {"down": S.down}


@app.post("/admin/roster/{ctx}")
async def admin_roster(ctx: str, request: Request):
    S.rosters[ctx] = json.loads(await request.body())
    return {"members": len(S.rosters[ctx])}


@app.get("/admin/state")
def admin_state():
    with S.lock:
        return {
            "scores": S.scores,
            "refused_while_down": S.refused_while_down,
            "items": S.items,
            "lineitems": list(S.lineitems.values()),
        }


def main():
    global S
    ap = argparse.ArgumentParser()
    ap.add_argument("--tool", required=True, help="the lab's base URL")
    ap.add_argument("--port", type=int, default=0)
    a = ap.parse_args()
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", a.port))
    sock.listen(128)
    port = sock.getsockname()[1]
    # `localhost`, not 127.0.0.1: the LMS and the lab are then different sites, as
    # in production, and the lab's cookies in the LMS's iframe are third-party.
    base = f"http://localhost:{port}"
    S = State(base, a.tool.rstrip("/"))
    config = uvicorn.Config(app, log_level="warning")
    server = uvicorn.Server(config)
    print(f"listening on {base}", flush=True)
    server.run(sockets=[sock])


if __name__ == "__main__":
    sys.exit(main())
