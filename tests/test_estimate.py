"""PlanAnimate's frame estimate (engine/estimate.py) against the real result, in-process on the real
network: within 2 frames where the estimate models the loop's holds (stops by gait, turns in place, stands,
jumps, walking backwards), within the stated tolerance everywhere (walking sideways, slopes, arrivals), also
on variations of the scenes the measurements were not all taken on."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import json_format

from pfnn_locomotion.proto import locomotion_pb2 as pb

SCENES = Path(__file__).resolve().parent.parent / "benchmarks" / "scenes"
WITHIN_2 = [
    "straight_walk",
    "circle",
    "square",
    "stand_still",
    "gait_sequence",
    "stop_crouch",
    "jump_flat",
    "end_facing",
    "turn_in_place",
    "backward",
]
STATED = ["strafe", "face_target", "arrival", "slope_30"]


def scene(name: str) -> pb.AnimateRequest:
    return json_format.Parse((SCENES / f"{name}.json").read_text(), pb.AnimateRequest())


def frames(engine, request) -> tuple[int, int, int]:
    """(result frames, estimated frames, stated tolerance) of the request's first character."""
    plan = engine.plan(request).characters[0]
    return engine.animate(request).characters[0].frame_count, plan.frame_count, plan.frame_tolerance


@pytest.mark.parametrize("name", WITHIN_2)
def test_the_estimate_is_within_2_frames(engine, name):
    got, estimate, tolerance = frames(engine, scene(name))
    assert abs(got - estimate) <= 2, (got, estimate)
    assert tolerance <= 4  # and it says so (2, or the jump's 4)


@pytest.mark.parametrize("name", STATED)
def test_the_estimate_is_within_its_stated_tolerance(engine, name):
    got, estimate, tolerance = frames(engine, scene(name))
    assert abs(got - estimate) <= tolerance, (got, estimate, tolerance)
    assert tolerance > 2  # the kinds the estimate does not model say so


@pytest.mark.parametrize(
    "gait,length_cm,yaw",
    [("GAIT_WALK", 450.0, None), ("GAIT_WALK", 1000.0, None), ("GAIT_JOG", 800.0, None), ("GAIT_WALK", 800.0, 1.1)],
)
def test_the_estimate_holds_off_the_benchmark_scenes(engine, gait, length_cm, yaw):
    """Paths the measurements were not taken on: walks either side of the short/long stop hold boundary, a
    jog, and a walk facing 63 degrees off the path, at 30 fps (the estimate resamples like the result)."""
    request = json.loads((SCENES / "straight_walk.json").read_text())
    c = request["characters"][0]
    c["pathXzCm"] = [0.0, 0.0, 300.0, length_cm]
    c["segments"] = [{"gait": gait, "endCm": length_cm}]
    if yaw is not None:
        c["segments"][0].update(facing="FACING_FIXED", facingYawRad=yaw)
    c["options"]["outputFps"] = 30
    got, estimate, tolerance = frames(engine, json_format.Parse(json.dumps(request), pb.AnimateRequest()))
    assert abs(got - estimate) <= tolerance and tolerance <= (2 if yaw is None else 8), (got, estimate)


def straight(length_cm: float, segment: dict) -> pb.AnimateRequest:
    request = json.loads((SCENES / "straight_walk.json").read_text())
    c = request["characters"][0]
    c["pathXzCm"] = [0.0, 0.0, 0.0, length_cm]
    c["segments"] = [dict(segment, endCm=length_cm)]
    return json_format.Parse(json.dumps(request), pb.AnimateRequest())


@pytest.mark.parametrize("length_cm", [300.0, 800.0])
def test_walking_backwards_is_within_2_frames_at_other_lengths(engine, length_cm):
    """The backward model (the network's speed and response, the full wait at the end) on lengths either
    side of the scene's 4 m: 300 and 800 cm were +42 and -145 frames with the old fixed speed."""
    got, estimate, tolerance = frames(engine, straight(length_cm, {"gait": "GAIT_WALK", "facing": "FACING_BACKWARD"}))
    assert abs(got - estimate) <= 2 and tolerance <= 3, (got, estimate, tolerance)


def test_a_steep_ramp_says_its_estimate_is_approximate(engine):
    """A 35 degree ramp (11 frames over the estimate, measured): the tolerance covers it (the old one,
    the same 6 for any terrain, did not)."""
    request = json.loads((SCENES / "slope_30.json").read_text())
    hf = request["terrain"]["heightfield"]
    heights = np.array(hf["heightsCm"], np.float64).reshape(hf["rows"], hf["cols"])
    z = hf["originZCm"] + hf["cellSizeCm"] * np.arange(hf["rows"])
    run = 230.0 / np.tan(np.radians(35.0))
    heights[:] = (np.tan(np.radians(35.0)) * np.clip(z - 300.0, 0.0, run))[:, None]
    hf["heightsCm"] = heights.ravel().tolist()
    request["characters"][0]["pathXzCm"] = [0.0, 0.0, 0.0, 600.0 + run]
    request["characters"][0]["segments"][0]["endCm"] = 600.0 + run
    got, estimate, tolerance = frames(engine, json_format.Parse(json.dumps(request), pb.AnimateRequest()))
    assert abs(got - estimate) <= tolerance and tolerance > 6, (got, estimate, tolerance)


def test_an_earlier_arrival_frame_is_within_the_stated_tolerance(engine):
    """The arrival scene with its jog's arrival 20 frames earlier: the corrected second run ends 16
    frames after the estimate (measured), over the old tolerance of 8."""
    request = json.loads((SCENES / "arrival.json").read_text())
    request["characters"][0]["segments"][1]["arrivalFrame"] -= 20
    got, estimate, tolerance = frames(engine, json_format.Parse(json.dumps(request), pb.AnimateRequest()))
    assert abs(got - estimate) <= tolerance, (got, estimate, tolerance)
