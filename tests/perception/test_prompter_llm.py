"""prompter=llm against a local OpenAI-compatible stand-in (http.server on port 0, in a thread): what it
sends (the seed's two prompts, the images as PNG data URLs, the key) and how it takes what comes back."""
import base64
import io
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from plugins.prompter.llm import LlmPrompter, parse_entity
from registry.options import InputError
from registry.testing import check_contract, check_options

CONF = Path(__file__).resolve().parents[2] / "conf"
EXTENDED = ("A red mug and a blue bowl sit on a tabletop. No hands, no human figures, no body parts appear "
            "at any time. The strings attach, the mug rises and is set down in the bowl.\n\nThe mug rests in "
            "the bowl. The video ends immediately upon task completion.")


def chat(content) -> dict:
    return {"choices": [{"message": {"role": "assistant", "content": content}}]}


class Server:
    """Answers each POST with the next (status, body) of ``answers``, recording the requests."""

    def __init__(self):
        self.answers: list[tuple[int, object]] = []
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                n = int(self.headers["Content-Length"])
                outer.requests.append({"path": self.path, "auth": self.headers.get("Authorization"),
                                       "body": json.loads(self.rfile.read(n))})
                status, body = outer.answers.pop(0)
                data = body.encode() if isinstance(body, str) else json.dumps(body).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()


@pytest.fixture(scope="module")
def server():
    s = Server()
    yield s
    s.httpd.shutdown()


@pytest.fixture
def prompter(server, monkeypatch):
    server.answers.clear()
    server.requests.clear()
    monkeypatch.setenv("TEST_LLM_KEY", "sk-test")
    return LlmPrompter(base_url=server.url, model="tiny", api_key_env="TEST_LLM_KEY", timeout_s=5, images=2)


def images(n=3):
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (12, 16, 3), dtype=np.uint8) for _ in range(n)]


def sent_images(request) -> list[np.ndarray]:
    parts = request["body"]["messages"][0]["content"]
    urls = [p["image_url"]["url"] for p in parts if p["type"] == "image_url"]
    assert all(u.startswith("data:image/png;base64,") for u in urls)
    return [np.asarray(Image.open(io.BytesIO(base64.b64decode(u.split(",", 1)[1])))) for u in urls]


def sent_text(request) -> str:
    return "".join(p["text"] for p in request["body"]["messages"][0]["content"] if p["type"] == "text")


def test_conforms():
    check_contract("prompter", LlmPrompter)
    check_options(LlmPrompter, CONF / "prompter" / "llm.yaml")


def test_valid_answer_gives_prompts_and_the_requests_carry_prompts_and_images(server, prompter):
    server.answers += [(200, chat(EXTENDED)), (200, chat("**Grasp:** Red Mug\nTarget: blue bowl"))]
    imgs = images()
    p = prompter.expand("Place the mug in the bowl", imgs)
    assert (p.base, p.extended, p.grasp, p.target) == ("Place the mug in the bowl", EXTENDED, "red mug", "blue bowl")
    extend, entities = server.requests
    assert extend["path"] == entities["path"] == "/v1/chat/completions"
    assert extend["auth"] == "Bearer sk-test" and extend["body"]["model"] == "tiny"
    # Figure 3.2 with the base prompt and the first ``images`` scenes, pixel for pixel
    assert "BASE PROMPT: Place the mug in the bowl" in sent_text(extend)
    assert "thin semi-transparent strings" in sent_text(extend).lower()
    got = sent_images(extend)
    assert len(got) == 2 and all(np.array_equal(a, b) for a, b in zip(got, imgs))
    # Figure 3.3 on the extended prompt alone
    assert "Entity Extraction Protocol" in sent_text(entities)
    assert f"INPUT PROMPT: {EXTENDED}" in sent_text(entities)
    assert sent_images(entities) == []


@pytest.mark.parametrize("answer", [
    "Grasp: red mug Target: grey bowl",  # on one line, as Figure 3.3 shows its output format
    "**Grasp:** Red Mug\nTarget: gray bowl.",
    "GRASP OBJECT: red mug\nTARGET OBJECT: gray bowl",
])
def test_entity_answer_forms(answer):
    assert (parse_entity(answer, "grasp", "w"), parse_entity(answer, "target", "w")) == ("red mug", "gray bowl")


@pytest.mark.parametrize("answers,says", [
    ([(200, {"id": "x"})], "no choices[0].message.content"),
    ([(200, "<html>not json</html>")], "not JSON"),
    ([(200, chat("   "))], "content is empty"),
    ([(200, chat(EXTENDED)), (200, chat("The grasped object is a mug."))], "no 'Grasp: <basic_color>"),
    ([(200, chat(EXTENDED)), (200, chat("Grasp: light blue plastic mug\nTarget: blue bowl"))], "colour among"),
    ([(200, chat(EXTENDED)), (200, chat("Grasp: red mug"))], "no 'Target:"),
    ([(500, {"error": {"message": "internal\nfailure"}})], "HTTP 500"),
])
def test_bad_answer_is_one_line_naming_the_endpoint(server, prompter, answers, says):
    server.answers += answers
    with pytest.raises(InputError) as e:
        prompter.expand("Place the mug in the bowl", images())
    msg = str(e.value)
    assert says in msg and server.url in msg and "\n" not in msg
    assert e.value.__cause__ is None  # no chained traceback from the HTTP client


def test_unreachable_endpoint_is_one_line():
    p = LlmPrompter(base_url="http://127.0.0.1:9/v1", api_key_env=None, timeout_s=2)
    with pytest.raises(InputError, match=r"127\.0\.0\.1:9/v1/chat/completions\): request failed"):
        p.expand("Place the mug in the bowl", images(1))


@pytest.mark.parametrize("base", ["", "   "])
def test_empty_base_prompt_is_rejected_before_any_request(server, prompter, base):
    with pytest.raises(InputError, match="base prompt is empty"):
        prompter.expand(base, images())
    assert server.requests == []


def test_preflight_names_the_missing_key_variable(monkeypatch):
    monkeypatch.delenv("TEST_LLM_MISSING_KEY", raising=False)
    with pytest.raises(InputError) as e:
        LlmPrompter(api_key_env="TEST_LLM_MISSING_KEY").preflight()
    assert str(e.value).startswith("prompter.api_key_env: ") and "TEST_LLM_MISSING_KEY" in str(e.value)
    assert "\n" not in str(e.value)
    monkeypatch.setenv("TEST_LLM_MISSING_KEY", "k")
    LlmPrompter(api_key_env="TEST_LLM_MISSING_KEY").preflight()
    LlmPrompter(api_key_env=None).preflight()  # a local server without a key
