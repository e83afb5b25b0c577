"""The record of a blur on a world (`cubefilt_core.service.record`): JSON round trip, records written before, errors."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import cubefilt_core as cf
from cubefilt_core.service import request as rq
from cubefilt_core.service.record import BlurRecord, LinkTarget, NodeWiring, RecordError, run_figures

BACKGROUND_WIRING = NodeWiring(
    scope="BACKGROUND", node="Environment Texture", original="forest.exr",
    added=("cubefilt blurred background", "cubefilt light path", "cubefilt camera mix"),
    targets=(LinkTarget("Background", "Color", False), LinkTarget("Spare", "Color", True)),
)


def full_record(**changes) -> BlurRecord:
    fields = dict(
        scope="BACKGROUND", node="Environment Texture", original="forest.exr", group="Sky", fake_user_before=False,
        key="0123456789abcdef0123", result="forest blur 15deg", alpha=15.0, requested_method="AUTO",
        tolerance=0.005, width=1024, region=((0.0, 1.0, 0.0, 31.5), (-1.0, 0.0, 0.0, 31.5)),
        notes=("outside the region: blurred at 256 px",), profile="bright_rim",
        added=BACKGROUND_WIRING.added, targets=BACKGROUND_WIRING.targets, method="exact", seconds=2.61,
        work_size=512, grid="equirect", measured_error=0.0031, computed_fraction=0.12,
        plan="the exact blur at 1/2 resolution",
    )
    return BlurRecord(**dict(fields, **changes))


def written_today(scope: str = "BACKGROUND", run: str = "info") -> dict:
    """A record built exactly as the add-on's `apply` wrote it before BlurRecord (a dict, then json.dumps).

    `run`: "info" (a blur that ran), "stamped" (a reused result: the figures
    stamped on its image) or "preview" (no figures).
    """
    if scope == "ALL":
        record = {"scope": "ALL", "node": "Environment Texture", "original": "sky.exr"}
    else:
        # targets were tuples (node name, socket identifier, muted): JSON lists
        record = {"scope": "BACKGROUND", "node": "Environment Texture", "original": "sky.exr",
                  "added": ["cubefilt blurred background", "cubefilt light path", "cubefilt camera mix"],
                  "targets": [("Background", "Color", False)]}
    notes = ["the scene has no camera: the whole sky is blurred (what any camera would see)."]
    record.update(
        group="", fake_user_before=True, key="aaaabbbbccccddddeeee", result="sky blur 20deg", alpha=20.0,
        profile="uniform", requested_method="AUTO", tolerance=0.005, width=256,
        region=[[0.0, 1.0, 0.0, 30.25]] if scope == "BACKGROUND" else None, notes=list(notes),
    )
    if run == "info":
        record.update(method="exact", seconds=0.412, work_size=128, grid="equirect", measured_error=0.0021,
                      computed_fraction=0.3, plan="blur at half resolution", notes=notes + ["from the run"])
    elif run == "stamped":
        record.update({"method": "exact", "seconds": 0.412, "work_size": 128, "grid": "equirect"})
    return json.loads(json.dumps(record))


# -- round trip -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("record", [
    full_record(),
    full_record(scope="ALL", added=(), targets=(), region=None, group="", profile="uniform"),
    full_record(method=None, seconds=None, work_size=None, grid=None, measured_error=None, computed_fraction=None,
                plan=None, notes=()),
    full_record(measured_error=None),
], ids=["background", "all", "preview", "no-error"])
def test_record_round_trip(record):
    text = record.to_json()
    assert BlurRecord.from_json(text) == record
    assert BlurRecord.from_json(text).to_json() == text


def test_record_unknown_figures_are_left_out_of_the_json():
    data = json.loads(full_record(seconds=None, computed_fraction=None, plan=None).to_json())
    assert "seconds" not in data and "computed_fraction" not in data and "plan" not in data
    assert data["method"] == "exact"
    assert "region" in json.loads(full_record(region=None).to_json())  # always written, null for the whole sky


def test_record_all_scope_writes_no_added_nodes_or_targets():
    data = json.loads(full_record(scope="ALL", added=(), targets=()).to_json())
    assert "added" not in data and "targets" not in data


def test_record_wiring_and_with_wiring():
    record = full_record()
    assert record.wiring == BACKGROUND_WIRING
    other = NodeWiring(scope="BACKGROUND", node="Env 2", original="forest.exr", added=("a", "b", "c"),
                       targets=(LinkTarget("Background", "Color"),))
    moved = record.with_wiring(other)
    assert moved.wiring == other and moved.key == record.key and moved.notes == record.notes


# -- records written before BlurRecord ---------------------------------------------------------------------------

@pytest.mark.parametrize("scope", ["BACKGROUND", "ALL"])
@pytest.mark.parametrize("run", ["info", "stamped", "preview"])
def test_record_reads_what_the_add_on_wrote_before(scope, run):
    data = written_today(scope, run)
    record = BlurRecord.from_json(json.dumps(data))
    assert record.scope == scope and record.node == "Environment Texture" and record.original == "sky.exr"
    assert record.alpha == 20.0 and isinstance(record.alpha, float) and record.width == 256
    assert record.fake_user_before is True and record.group == "" and record.profile == "uniform"
    if scope == "BACKGROUND":
        assert record.targets == (LinkTarget("Background", "Color", False),)
        assert record.added[2] == "cubefilt camera mix"
        assert record.region == ((0.0, 1.0, 0.0, 30.25),)
    else:
        assert record.added == () and record.targets == () and record.region is None
    if run == "info":
        assert record.method == "exact" and record.computed_fraction == 0.3 and record.notes[-1] == "from the run"
    elif run == "stamped":
        assert record.seconds == 0.412 and record.computed_fraction is None and record.plan is None
    else:
        assert record.method is None and record.seconds is None
    # written back: the same JSON document
    assert json.loads(record.to_json()) == data


def test_record_reads_early_records():
    # before the bokeh profile, and when targets had no muted flag
    data = written_today("BACKGROUND")
    del data["profile"]
    data["targets"] = [["Background", "Color"]]
    record = BlurRecord.from_json(json.dumps(data))
    assert record.profile == "uniform" and record.targets == (LinkTarget("Background", "Color", False),)


def test_record_null_error_reads_as_unknown():
    data = dict(written_today(), measured_error=None)
    record = BlurRecord.from_json(json.dumps(data))
    assert record.measured_error is None
    assert "measured_error" not in json.loads(record.to_json())


def test_record_ignores_unknown_keys():
    data = dict(written_today(), future_setting=[1, 2], seconds_per_frame=0.1)
    assert BlurRecord.from_json(json.dumps(data)) == BlurRecord.from_json(json.dumps(written_today()))


# -- malformed records -------------------------------------------------------------------------------------------

def _with(**changes) -> str:
    return json.dumps(dict(written_today(), **changes))


def _without(key: str, scope: str = "BACKGROUND") -> str:
    data = written_today(scope)
    del data[key]
    return json.dumps(data)


@pytest.mark.parametrize("text, message", [
    ("{", "not valid JSON"),
    ('{"scope": "ALL",', "not valid JSON"),
    ("", "not valid JSON"),
    ("[1, 2]", "must be a JSON object; got list"),
    ('"ALL"', "must be a JSON object; got str"),
    (_without("alpha"), "has no 'alpha'"),
    (_without("scope"), "has no 'scope'"),
    (_without("result", "ALL"), "has no 'result'"),
    (_without("targets"), "has no 'targets'"),
    (_with(scope="SKY"), "'scope' in the cubefilt record must be one of BACKGROUND, ALL; got 'SKY'"),
    (_with(alpha="15"), "'alpha' in the cubefilt record must be a number; got '15'"),
    (_with(alpha=True), "'alpha' in the cubefilt record must be a number; got True"),
    (_with(width=256.5), "'width' in the cubefilt record must be an integer; got 256.5"),
    (_with(fake_user_before="yes"), "'fake_user_before' in the cubefilt record must be true or false"),
    (_with(node=3), "'node' in the cubefilt record must be a string; got 3"),
    (_with(notes="a note"), "'notes' in the cubefilt record must be a list of strings"),
    (_with(region=[[0.0, 1.0, 0.0]]), "'region' in the cubefilt record must be null or a list of [x, y, z, half_deg]"),
    (_with(region=[[0.0, 1.0, 0.0, "30"]]), "'region' in the cubefilt record must be a number"),
    (_with(targets=[["Background"]]), "'targets' in the cubefilt record must be a list of [node, socket, muted]"),
    (_with(targets=[["Background", "Color", "no"]]), "'targets' in the cubefilt record must be true or false"),
    (_with(seconds="2 s"), "'seconds' in the cubefilt record must be a number"),
    (_with(method=5), "'method' in the cubefilt record must be a string"),
])
def test_record_from_json_invalid(text, message):
    with pytest.raises(RecordError) as caught:
        BlurRecord.from_json(text)
    assert message in str(caught.value)
    assert isinstance(caught.value, ValueError) and isinstance(caught.value, cf.CubefiltError)


def test_record_from_json_needs_text():
    with pytest.raises(TypeError, match="must be a JSON string; got dict"):
        BlurRecord.from_json(written_today())


# -- made from a request -----------------------------------------------------------------------------------------

def test_record_for_request_holds_what_apply_wrote():
    img = (np.random.default_rng(0).random((16, 32, 3)) * 4).astype(np.float32)
    req = rq.prepare_request(40.0, scope="BACKGROUND", source_name="sky.exr", source_size=(32, 16),
                             source_digest=rq.pixels_digest(img), region=[(np.array([0.0, 1.0, 0.0]), 60.0)])
    _, info = cf.blur_equirect(img, req.alpha_deg, req.core_method, where=req.region, outside=req.outside,
                               return_info=True)
    wiring = NodeWiring(scope="BACKGROUND", node="Environment Texture", original="sky.exr",
                        added=("x", "y", "z"), targets=(LinkTarget("Background", "Color", False),))
    record = BlurRecord.for_request(req, wiring, group="", fake_user_before=False, result=req.result_name,
                                    notes=("a note",) + tuple(info.notes), figures=run_figures(info))
    data = json.loads(record.to_json())
    assert list(data) == [  # the keys, in the order the add-on has always written them
        "scope", "node", "original", "added", "targets", "group", "fake_user_before", "key", "result", "alpha",
        "profile", "requested_method", "tolerance", "width", "region", "notes", "method", "seconds", "work_size",
        "grid", "measured_error", "computed_fraction", "plan", "outside_work_size",
    ]
    assert data["key"] == req.key and data["result"] == "Blurred sky 40°" and data["alpha"] == 40.0
    assert data["requested_method"] == "AUTO" and data["tolerance"] == 0.005 and data["width"] == 32
    assert data["region"] == [[0.0, 1.0, 0.0, 60.0]] and data["method"] == info.method
    assert data["seconds"] == round(info.seconds, 3) and data["computed_fraction"] == info.computed_fraction
    assert data["notes"][0] == "a note"
    with pytest.raises(TypeError, match="figures must be among"):
        BlurRecord.for_request(req, wiring, group="", fake_user_before=False, result="r", notes=(),
                               figures={"speed": 1.0})


def test_record_summary_counts_unknown_figures_as_nothing():
    assert full_record().summary() == rq.blur_summary(15.0, 2.61, 0.12, 0.0031)
    preview = full_record(seconds=None, computed_fraction=None, measured_error=None)
    assert preview.summary() == rq.blur_summary(15.0, 0.0)
    assert full_record().summary(reused=True).startswith("Reused the 15° blur")


def test_record_needs_no_blender():
    code = "import sys, cubefilt_core.service.record, cubefilt_core.service.request; assert 'bpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_record_of_an_animated_bake_round_trips_and_still_records_omit_it():
    baked = full_record(scope="ALL", added=(), targets=(), sequence=(20, 43, 21), image_user_before=(1, 1, 0, False))
    data = json.loads(baked.to_json())
    assert data["sequence"] == [20, 43, 21] and data["image_user_before"] == [1, 1, 0, False]
    assert BlurRecord.from_json(baked.to_json()) == baked
    still = json.loads(full_record().to_json())
    assert "sequence" not in still and "image_user_before" not in still
    with pytest.raises(RecordError, match="'sequence'"):
        BlurRecord.from_json(json.dumps(dict(data, sequence=[20, 43])))
    with pytest.raises(RecordError, match="'image_user_before'"):
        BlurRecord.from_json(json.dumps(dict(data, image_user_before=[1, 1, 0, "yes"])))


def test_record_of_an_animated_bake_keeps_its_blur_range():
    baked = full_record(scope="ALL", added=(), targets=(), sequence=(1, 24, 22), alpha_range=(0.34, 4.1))
    assert json.loads(baked.to_json())["alpha_range"] == [0.34, 4.1]
    assert BlurRecord.from_json(baked.to_json()) == baked
    assert "alpha_range" not in json.loads(full_record().to_json())
    data = json.loads(baked.to_json())
    for bad in ([4.1, 0.34], [0.34], [-1.0, 2.0], ["0.34", 4.1]):
        with pytest.raises(RecordError, match="'alpha_range'"):
            BlurRecord.from_json(json.dumps(dict(data, alpha_range=bad)))


def test_record_headline_says_what_the_shown_image_is():
    assert full_record().headline() == "forest.exr: the background blurred 15°, bright rim bokeh"
    assert full_record(scope="ALL", profile="uniform").headline() == "forest.exr: the world blurred 15°"
    baked = full_record(profile="uniform", sequence=(1, 24, 22), alpha_range=(0.34, 4.1))
    headline = baked.headline()
    # the range of the shot's blur, once; the frames and the image count once
    assert headline == "forest.exr: the background blurred 0.34° to 4.1°, frames 1-24 in 22 distinct blurs"
    constant = full_record(profile="uniform", sequence=(5, 5, 1), alpha_range=(4.0, 4.0)).headline()
    assert constant == "forest.exr: the background blurred 4°, frame 5 in 1 distinct blur"
    # a record written before the range was kept: its one angle
    assert "blurred 15°, frames 1-24" in full_record(profile="uniform", sequence=(1, 24, 22)).headline()


def test_changed_settings_names_what_would_give_another_blur():
    base = dict(source_name="sky.exr", source_size=(256, 128), method="AUTO", tolerance=0.005, scope="BACKGROUND")
    wiring = NodeWiring(scope="BACKGROUND", node="Environment Texture", original="sky.exr")
    record = BlurRecord.for_request(rq.prepare_request(12.0, **base, source_digest="d"), wiring, group="",
                                    fake_user_before=False, result="r", notes=())
    assert record.changed_settings(rq.prepare_request(12.0, **base)) == ()
    assert record.changed_settings(rq.prepare_request(12.00001, **base)) == ()  # below the key's rounding
    changes = {"Blur": dict(alpha_deg=9.0), "Bokeh": dict(profile="BRIGHT_RIM"), "Method": dict(method="EXACT"),
               "Accuracy": dict(tolerance=0.02), "Scope": dict(scope="ALL"), "Resolution": dict(resolution=128)}
    for name, change in changes.items():
        asked = {**base, "alpha_deg": 12.0, **change}
        assert record.changed_settings(rq.prepare_request(**asked)) == (name,), name
    exact = BlurRecord.for_request(rq.prepare_request(12.0, **{**base, "method": "EXACT"}, source_digest="d"),
                                   wiring, group="",
                                   fake_user_before=False, result="r", notes=())
    assert exact.changed_settings(rq.prepare_request(12.0, **{**base, "method": "EXACT", "tolerance": 0.02})) == ()
    both = rq.prepare_request(9.0, **{**base, "scope": "ALL"})
    assert record.changed_settings(both) == ("Blur", "Scope")
    animated = dataclasses.replace(record, sequence=(1, 24, 5))  # its alpha is the shot's smallest: not compared
    assert animated.changed_settings(rq.prepare_request(30.0, **base)) == ()
