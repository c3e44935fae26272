"""Model clients against a local fake Gemini endpoint (never the internet), the cache, the pipeline end to end."""

from __future__ import annotations

import json
import re
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from etp_rl.data.annotate import (
    AnnotateConfig,
    CachedClient,
    Landmark,
    LocalAnnotator,
    RateLimiter,
    ResponseCache,
    TrajectoryInput,
    ViewpointTruth,
    annotate_trajectories,
    to_episodes,
)
from etp_rl.data.annotate.stats import words

genai = pytest.importorskip("google.genai", reason="pip install 'etp-rl[gemini]' to test the Gemini client")
from etp_rl.data.annotate import GeminiClient  # noqa: E402


def valid_answer_for(prompt: str) -> str:
    """What a well-behaved model answers: two descriptions per listed sub-task."""
    out = {}
    for key, k in re.findall(r"Scheme ([A-E]) \((\d) sub-task", prompt):
        out[key] = [[f"Walk ahead part {i} of {key} and turn left.", f"Go on to part {i} of {key}."]
                    for i in range(int(k))]
    return json.dumps(out)


class FakeGemini:
    """A local HTTP server speaking the generateContent REST shape; ``script`` decides each answer."""

    def __init__(self, script=None):
        self.calls: list[dict] = []
        self.script = script or (lambda n, body: (200, valid_answer_for(body["contents"][0]["parts"][0]["text"])))
        fake = self

        class H(BaseHTTPRequestHandler):
            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["content-length"])))
                with lock:
                    fake.calls.append({"path": self.path, "body": body, "key": self.headers.get("x-goog-api-key")})
                    n = len(fake.calls)
                status, text = fake.script(n, body)
                if status == 200:
                    payload = {"candidates": [{"content": {"role": "model", "parts": [{"text": text}]},
                                               "finishReason": "STOP"}]}
                else:
                    payload = {"error": {"code": status, "message": text, "status": "FAKE"}}
                out = json.dumps(payload).encode()
                self.send_response(status)
                self.send_header("content-type", "application/json")
                self.send_header("content-length", str(len(out)))
                self.end_headers()
                self.wfile.write(out)

            def log_message(self, *a):
                pass

        lock = threading.Lock()
        self.server = ThreadingHTTPServer(("127.0.0.1", 0), H)
        self.url = f"http://127.0.0.1:{self.server.server_port}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def fake():
    servers = []

    def make(script=None):
        servers.append(FakeGemini(script))
        return servers[-1]

    yield make
    for s in servers:
        s.close()


def client(url, sleeps=None, **kw):
    kw.setdefault("requests_per_minute", 1e6)
    return GeminiClient(api_key="test-key", base_url=url, sleep=(sleeps.append if sleeps is not None else
                                                                 (lambda s: None)), **kw)


def world_trajs(n=4, h=24, w=24):
    """Small L-shaped trajectories (straight, left, straight) with truth, plus one that doubles back (dropped)."""
    pos = np.array([[0, 0, 0], [0, 0, -2], [-2, 0, -2], [-4, 0, -2]], float)
    truth = (ViewpointTruth("hallway", (Landmark("door", "front"),)),
             ViewpointTruth("hallway", (Landmark("sofa", "left", "red"),)),
             ViewpointTruth("kitchen", (Landmark("table", "front", "wooden"),)),
             ViewpointTruth("kitchen", (Landmark("sink", "front"), Landmark("oven", "left"))))
    rng = np.random.default_rng(0)
    trajs = [TrajectoryInput(f"t{i}", "s0", pos + [i, 0, 0], 0.0, truth=truth,
                             views=rng.integers(0, 255, (4, 12, 3, h, w), dtype=np.uint8),
                             source_instruction="go left and stop at the sink") for i in range(n)]
    back = np.array([[0, 0, 0], [0, 0, -2], [0, 0, 0.0]])
    trajs.append(TrajectoryInput("back", "s0", back, 0.0, truth=truth[:3],
                                 views=np.zeros((3, 12, 3, h, w), np.uint8)))
    return trajs


def test_gemini_success_sends_prompt_and_images(fake):
    f = fake()
    c = client(f.url, concurrency=2)
    res, st = annotate_trajectories(world_trajs(3), c, cfg=AnnotateConfig(batch_size=2))
    assert st.annotated == 3 and st.dropped_arrow_out_of_view == 1 and st.trajectories_in == 4
    assert all(len(r.instructions) == 6 for r in res)
    assert len(f.calls) == 3
    call = f.calls[0]
    assert call["path"].endswith("models/gemini-2.0-flash:generateContent") and call["key"] == "test-key"
    parts = call["body"]["contents"][0]["parts"]
    images = [p for p in parts if "inlineData" in p or "inline_data" in p]
    assert len(images) == 4  # one composite PNG per viewpoint
    blob = images[0].get("inlineData") or images[0]["inline_data"]
    assert blob.get("mimeType", blob.get("mime_type")) == "image/png"
    assert "10-25 words" in parts[0]["text"]
    assert call["body"]["generationConfig"]["responseMimeType"] == "application/json"


def test_gemini_retries_transient_then_succeeds(fake):
    f = fake(lambda n, body: (429, "slow down") if n == 1 else (503, "busy") if n == 2 else
             (200, valid_answer_for(body["contents"][0]["parts"][0]["text"])))
    sleeps: list[float] = []
    c = client(f.url, sleeps, concurrency=1, initial_backoff_s=1.0, max_backoff_s=3.0)
    res, st = annotate_trajectories(world_trajs(1)[:1], c)
    assert st.annotated == 1 and st.client_errors == 0 and len(f.calls) == 3
    assert len(sleeps) == 2 and 0 <= sleeps[0] <= 1.0 and 0 <= sleeps[1] <= 2.0  # full-jitter back-off bounds


def test_gemini_non_retryable_and_give_up_are_recorded(fake):
    f = fake(lambda n, body: (400, "bad request"))
    c = client(f.url, max_retries=3)
    res, st = annotate_trajectories(world_trajs(2)[:2], c)
    assert res == [] and st.client_errors == 2 and len(f.calls) == 2  # 400 is not retried
    assert "HTTP 400" in st.failures["t0"]
    g = fake(lambda n, body: (500, "down"))
    res, st = annotate_trajectories(world_trajs(1)[:1], client(g.url, max_retries=2))
    assert st.client_errors == 1 and len(g.calls) == 3 and "gave up after 3" in st.failures["t0"]


def test_gemini_network_error_is_recorded_not_raised():
    c = GeminiClient(api_key="k", base_url="http://127.0.0.1:9", max_retries=1, sleep=lambda s: None, timeout_s=2)
    res, st = annotate_trajectories(world_trajs(1)[:1], c)
    assert res == [] and st.client_errors == 1 and "gave up after 2" in st.failures["t0"]


def test_parse_failure_recorded_and_reasked(fake):
    f = fake(lambda n, body: (200, "I cannot answer in JSON") if n == 1 else
             (200, valid_answer_for(body["contents"][0]["parts"][0]["text"])))
    res, st = annotate_trajectories(world_trajs(1)[:1], client(f.url), cfg=AnnotateConfig(parse_retries=1))
    assert st.parse_failures == 1 and st.annotated == 1 and len(f.calls) == 2
    g = fake(lambda n, body: (200, '{"A": "nope"}'))
    res, st = annotate_trajectories(world_trajs(1)[:1], client(g.url), cfg=AnnotateConfig(parse_retries=0))
    assert st.parse_failures == 1 and st.annotated == 0 and "parse" in st.failures["t0"]


def test_cache_resumes_without_paying_twice(fake, tmp_path):
    fail_t1 = {"on": True}

    def script(n, body):
        text = body["contents"][0]["parts"][0]["text"]
        if fail_t1["on"] and n == 2:  # the 2nd request fails: an "interrupted" run
            return 500, "boom"
        return 200, valid_answer_for(text)

    f = fake(script)
    db = tmp_path / "cache.sqlite"
    c1 = CachedClient(client(f.url, concurrency=1, max_retries=0), ResponseCache(db))
    res1, st1 = annotate_trajectories(world_trajs(3), c1)
    assert st1.annotated == 2 and st1.client_errors == 1 and len(f.calls) == 3
    fail_t1["on"] = False
    c2 = CachedClient(client(f.url, concurrency=1), ResponseCache(db))  # a new process: same cache file
    res2, st2 = annotate_trajectories(world_trajs(3), c2)
    assert st2.annotated == 3 and st2.cache_hits == 2 and len(f.calls) == 4  # only the failed one re-sent
    same = {r.traj_id: r.instructions for r in res1}
    assert all(same[r.traj_id] == r.instructions for r in res2 if r.traj_id in same)


def test_rate_limiter_spaces_requests():
    t = {"now": 0.0}
    slept: list[float] = []

    def sleep(s):
        slept.append(s)

    lim = RateLimiter(60.0, clock=lambda: t["now"], sleep=sleep)
    for _ in range(3):
        lim.acquire()
    assert slept == pytest.approx([1.0, 2.0])  # slots at 0, 1, 2 s
    with pytest.raises(ValueError):
        RateLimiter(0)


def test_gemini_needs_key(monkeypatch):
    monkeypatch.delenv("GEMINI_API_KEY", raising=False)
    monkeypatch.delenv("GOOGLE_API_KEY", raising=False)
    with pytest.raises(ValueError, match="API key"):
        GeminiClient()


def test_local_annotator_is_true_and_varied(tmp_path):
    trajs = world_trajs(4)
    res, st = annotate_trajectories(trajs, LocalAnnotator(seed=0), cfg=AnnotateConfig(png_dir=str(tmp_path)))
    assert st.annotated == 4 and st.dropped_arrow_out_of_view == 1 and st.parse_failures == 0
    assert st.instructions_per_trajectory == 6 and st.mean_words > st.source_mean_words
    allowed_objects = {"door", "sofa", "table", "sink", "oven"}
    vocab_objects = {"door", "sofa", "table", "sink", "oven", "bed", "chair", "fireplace", "stairs", "toilet"}
    for r in res:
        assert len(set(r.instructions)) == 6  # six distinct instructions
        for s in r.instructions:
            w = set(words(s))
            assert "right" not in w  # the path only turns left (no hallucinated turns)
            assert w & vocab_objects <= allowed_objects  # only landmarks that are in the composites
            assert not (w & {"bedroom", "bathroom", "office"})
    full = [s for r in res for s in r.instructions[:2]]  # scheme A: one sub-task = the whole path
    assert all("left" in words(s) for s in full)
    assert len(list(tmp_path.glob("*.png"))) == 4 * 4
    again, _ = annotate_trajectories(trajs, LocalAnnotator(seed=0))
    assert [r.instructions for r in again] == [r.instructions for r in res]  # deterministic


def test_turn_around_prefix_and_episodes():
    pos = np.array([[0, 0, 0], [0, 0, 2], [-2, 0, 2]], float)  # first move backwards
    truth = (ViewpointTruth("bedroom"), ViewpointTruth("bedroom"), ViewpointTruth("hallway"))
    t = TrajectoryInput(7, "s1", pos, 0.0, truth=truth, views=np.zeros((3, 3, 3, 8, 8), np.uint8))
    res, st = annotate_trajectories([t], LocalAnnotator())
    assert st.turn_around == 1
    assert all(s.startswith("Turn around, ") for s in res[0].instructions)
    eps = to_episodes(res, first_episode_id=10)
    assert len(eps) == 6 and {e.task_id for e in eps} == {3} and eps[0].episode_id == 10
    assert eps[0].start_rotation == pytest.approx((0, 0, 0, 1))  # the original heading, not the re-oriented one
    assert eps[0].reference_path[-1] == (-2.0, 0.0, 2.0) and eps[0].goals[0].position == (-2.0, 0.0, 2.0)
    assert [e.info["annotation"]["scheme"] for e in eps] == list("AABBCC")


def test_local_annotator_without_truth_is_an_error_not_a_crash():
    t = world_trajs(1)[0]
    t = TrajectoryInput(t.traj_id, t.scene_id, t.positions, 0.0, views=t.views)
    res, st = annotate_trajectories([t], LocalAnnotator())
    assert res == [] and st.client_errors == 1 and "ViewpointTruth" in st.failures["t0"]


if __name__ == "__main__":
    pytest.main([__file__])
