"""`tiltlab lsp` driven over stdio as an editor drives it: initialize, didOpen, didChange, hover,
completion, definition, codeAction, shutdown and exit, on the shipped 8-step procedure."""

import time

import pytest
from lsp_client import ROOT, Client, uri

EIGHT_STEP = ROOT / "procedures" / "paper-triaxial-8step.yaml"
TEXT = EIGHT_STEP.read_text(encoding="utf-8")
LINES = TEXT.splitlines()
STEP5 = next(i for i, line in enumerate(LINES) if line.startswith("  - measure: step inner"))  # 0-based
STEP7 = next(i for i, line in enumerate(LINES) if line.startswith("  - measure: step middle"))
PARAMS = next(i for i, line in enumerate(LINES) if line.startswith("params:"))
STATION = next(i for i, line in enumerate(LINES) if line.startswith("station:"))


@pytest.fixture(scope="module")
def session():
    client = Client()
    caps = client.initialize()["capabilities"]
    doc = client.open(EIGHT_STEP, TEXT)
    _, diags = client.diagnostics(doc)
    yield client, doc, caps, diags
    assert client.close() == 0


def at(line: int, character: int) -> dict:
    return {"line": line, "character": character}


def ask(client, method: str, doc: str, line: int, character: int, **extra):
    return client.request(method, {"textDocument": {"uri": doc}, "position": at(line, character), **extra})


def labels(answer) -> list[str]:
    items = answer["items"] if isinstance(answer, dict) else answer
    return [i["label"] for i in items]


def test_initialize_advertises_what_the_server_does(session):
    _, _, caps, _ = session
    assert caps["hoverProvider"] and caps["definitionProvider"]
    assert "$" in caps["completionProvider"]["triggerCharacters"]
    assert "quickfix" in caps["codeActionProvider"]["codeActionKinds"]


def test_did_open_publishes_the_two_w451_at_steps_5_and_7(session):
    _, _, _, diags = session
    assert [(d["code"], d["range"]["start"]["line"], d["range"]["start"]["character"]) for d in diags] == [
        ("W451", STEP5, 4), ("W451", STEP7, 4)]
    assert all(d["severity"] == 2 and d["source"] == "tiltlab" for d in diags)
    assert "choose the pose for a target increment" in diags[0]["relatedInformation"][0]["message"]
    assert diags[0]["range"]["end"]["character"] == 4 + len("measure")  # the word, not one character


def test_hover_on_a_measure_shows_pose_increments_sigma_verdict_range_and_time(session):
    client, doc, _, _ = session
    text = ask(client, "textDocument/hover", doc, STEP5, 20)["contents"]["value"]
    assert "**step 5**" in text and "estimated" in text
    assert "pose outer 0°, middle 90°, inner 0°" in text
    assert "| x | -9.402e-11 g | 3.01e-07 g | degenerate: below the floor (W451) |" in text
    assert "| z | +9.696e-06 g | — | not measured |" in text
    assert "effective range of inner at this pose" in text and "[-5.9201°, 5.9190°]" in text


def test_hover_on_a_parameter_shows_its_value_with_units(session):
    client, doc, _, _ = session
    col = LINES[STEP7].index("$step") + 2
    text = ask(client, "textDocument/hover", doc, STEP7, col)["contents"]["value"]
    assert text.startswith("**$step** = `2 arcsec` = 9.69627e-06 rad (angle)")


def test_hover_on_a_diagnostic_shows_its_code_documentation(session):
    client, doc, _, _ = session
    text = ask(client, "textDocument/hover", doc, STEP7, 6)["contents"]["value"]
    assert text.startswith("**W451 — degenerate increment.**")
    assert "**step 7**" in text  # and what the dry run knows there


def test_completion_of_statements_frames_params_units_and_measure_options(tmp_path, session):
    client, _, _, _ = session
    lines = [*LINES[:STEP7 + 2], "  - ", "  - move ", "  - move inner by $", "  - move inner by 2 ",
             "  - wait 3 ", "  - measure: step inner by $step", "    axes: [", "    ", "    design: "]
    doc = client.open(tmp_path / "typing.yaml", TEXT)  # a file that parses, then the typing goes on
    client.diagnostics(doc)
    client.change(doc, "\n".join(lines) + "\n", 2)  # that does not parse: the names come from the last parse
    client.diagnostics(doc)
    base = STEP7 + 2

    def got(row: int) -> list[str]:
        return labels(ask(client, "textDocument/completion", doc, base + row, len(lines[base + row])))

    assert {"move", "home", "start imu", "wait", "measure:", "repeat:"} <= set(got(0))
    assert got(1) == ["outer", "middle", "inner"]
    assert got(2) == ["$step", "$bound", "$dwell", "$settle"]
    assert got(3) == ["rad", "mrad", "urad", "deg", "arcmin", "arcsec"]
    assert got(4) == ["s", "ms", "us", "min", "h"]
    assert got(6) == ["x", "y", "z"]
    assert {"axes:", "dwell:", "repeat:", "design:", "approach:"} <= set(got(7)) and "measure:" not in got(7)
    assert got(8) == ["before-after", "before-after-back"]


def test_definition_from_a_parameter_and_from_station(session):
    client, doc, _, _ = session
    col = LINES[STEP5].index("$step") + 1
    loc = ask(client, "textDocument/definition", doc, STEP5, col)
    assert loc["uri"] == doc
    assert loc["range"]["start"] == at(PARAMS, LINES[PARAMS].index("step"))
    loc = ask(client, "textDocument/definition", doc, STATION, 12)
    assert loc["uri"] == uri(ROOT / "procedures" / "stations" / "paper.yaml")


def apply(text: str, edits: list[dict]) -> str:
    lines = text.splitlines(keepends=True)
    for e in sorted(edits, key=lambda e: (e["range"]["start"]["line"], e["range"]["start"]["character"]),
                    reverse=True):
        s, t = e["range"]["start"], e["range"]["end"]
        head = "".join(lines[:s["line"]]) + lines[s["line"]][:s["character"]] if s["line"] < len(lines) else text
        tail = lines[t["line"]][t["character"]:] + "".join(lines[t["line"] + 1:]) if t["line"] < len(lines) else ""
        text = head + e["newText"] + tail
        lines = text.splitlines(keepends=True)
    return text


def test_code_action_applies_the_hints_pose_and_the_check_then_agrees(tmp_path, session):
    client, _, _, _ = session
    path = tmp_path / "fix.yaml"
    text = TEXT.replace("station: stations/paper.yaml", f"station: {ROOT / 'procedures/stations/paper.yaml'}")
    doc = client.open(path, text)
    _, diags = client.diagnostics(doc)
    step7 = [d for d in diags if d["range"]["start"]["line"] == STEP7]
    assert [d["code"] for d in step7] == ["W451"]
    actions = client.request("textDocument/codeAction", {"textDocument": {"uri": doc}, "range": step7[0]["range"],
                                                         "context": {"diagnostics": step7}})
    assert [a["title"] for a in actions] == ["W451: `move middle to 2.955559 deg` before the measure"]
    fixed = apply(text, actions[0]["edit"]["changes"][doc])
    assert fixed.splitlines()[STEP7] == "  - move middle to 2.955559 deg"
    client.change(doc, fixed, 2)
    _, after = client.diagnostics(doc)
    assert [d["code"] for d in after if d["range"]["start"]["line"] == STEP7 + 1] != ["W451"]
    assert not any(d["code"] == "W451" and d["range"]["start"]["line"] == STEP7 + 1 for d in after)


def test_code_action_sets_approach_where_w460_says_so(tmp_path, session):
    client, _, _, _ = session
    text = (f"tiltlab: 1\nprocedure: t\nstation: {ROOT / 'procedures/stations/paper.yaml'}\n"
            "params: {step: 10 arcsec, bound: 24 ug, dwell: 20 s, settle: 5 s}\nsteps:\n  - start imu\n"
            "  - move outer to 0 deg, inner to 0 deg, middle to 1.8315487224227387 rad\n"
            "  - measure: step middle by $step\n    axes: [y]   # the staircase's rung\n    repeat: 3\n  - home\n")
    doc = client.open(tmp_path / "w460.yaml", text)
    _, diags = client.diagnostics(doc)
    w460 = [d for d in diags if d["code"] == "W460"]
    assert len(w460) == 1
    actions = client.request("textDocument/codeAction", {"textDocument": {"uri": doc}, "range": w460[0]["range"],
                                                         "context": {"diagnostics": w460}})
    assert [a["title"] for a in actions] == ["W460: `approach: true`"]
    fixed = apply(text, actions[0]["edit"]["changes"][doc])
    assert "    repeat: 3\n    approach: true\n  - home\n" in fixed
    client.change(doc, fixed, 2)
    _, after = client.diagnostics(doc)
    assert "W460" not in [d["code"] for d in after]


def test_did_change_publishes_the_new_error_for_that_version(session):
    client, doc, _, _ = session
    broken = TEXT.replace("  - move inner to 0 deg", "  - move iner to 0 deg")
    client.change(doc, broken, 7)
    _, diags = client.diagnostics(doc)
    row = next(i for i, line in enumerate(LINES) if line.startswith("  - move inner to 0 deg"))
    assert [(d["code"], d["range"]["start"]) for d in diags] == [("E106", at(row, 9))]
    assert diags[0]["relatedInformation"][0]["message"] == "did you mean 'inner'?"
    client.change(doc, TEXT, 8)
    _, diags = client.diagnostics(doc)
    assert [d["code"] for d in diags] == ["W451", "W451"]


SLOW = """tiltlab: 1
procedure: slow
station: {station}
steps:
  - start imu
  - repeat: 40000
    steps:
      - move inner by 1 arcsec
      - move inner by -1 arcsec
      - wait 1 s
"""


def test_a_change_cancels_the_check_that_runs(tmp_path, session):
    """A newer text's diagnostics come well before the superseded check could have ended, and the
    superseded text's are never published."""
    client, _, _, _ = session
    slow = SLOW.format(station=ROOT / "procedures/stations/paper.yaml")
    alone = client.open(tmp_path / "alone.yaml", slow)
    t0 = time.monotonic()
    t_done, _ = client.diagnostics(alone)
    slow_s = t_done - t0
    assert slow_s > 1.0  # long enough that a check which is not cancelled shows
    doc = client.open(tmp_path / "typing.yaml", slow, version=1)
    time.sleep(0.3)  # its check has begun (didOpen checks at once)
    fast = slow.replace("repeat: 40000", "repeat: 2")
    t_change = time.monotonic()
    client.change(doc, fast, 2)
    t_pub, diags = client.diagnostics(doc)
    assert t_pub - t_change < slow_s / 2
    assert [d["code"] for d in diags] == []
    client.notify("textDocument/hover", {})  # noise the server must ignore without an answer
    time.sleep(0.2)
    while not client.notes.empty():  # nothing more for that document: version 1's check was dropped
        _, note = client.notes.get()
        assert note.get("params", {}).get("uri") != doc


@pytest.mark.clock
def test_diagnostics_arrive_soon_after_a_change(session):
    """Debounced, not delayed: well under a second for the shipped 8-step (bench/bench_lsp.py measures it)."""
    client, doc, _, _ = session
    client.change(doc, TEXT + "\n", 20)
    t0 = time.monotonic()
    t, _ = client.diagnostics(doc)
    assert t - t0 < 2.0


def test_a_station_file_is_checked_as_a_station(tmp_path, session):
    client, _, _, _ = session
    text = (ROOT / "procedures/stations/paper.yaml").read_text(encoding="utf-8")
    doc = client.open(tmp_path / "station.yaml", text)
    _, diags = client.diagnostics(doc)
    assert diags == []
    row = text.splitlines().index("table:")
    client.change(doc, text.replace("table:\n", "table:\n  frobnicate: 3\n", 1), 2)
    _, diags = client.diagnostics(doc)
    assert [(d["code"], d["range"]["start"], d["message"]) for d in diags] == [
        ("E201", at(row + 1, 2), "station.table: unknown key 'frobnicate'")]
