"""``grasp-planner hand MODEL`` and ``grasp-planner plan MESH --hand MODEL ...``: the command
line gives the library's answer (docs/library/hand-plan.md) and names what is wrong."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from planner import (
    DEMO_HAND_FREE,
    DEMO_HAND_JOINTS,
    DEMO_HAND_WRIST,
    HandPose,
    Plane,
    demo_hand,
    load_hand,
    load_mesh,
    plan,
    torus1225,
)
from planner.hands import demo_hand_path
from service.cli import main


@pytest.fixture(scope="module")
def torus_stl(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hand") / "torus.stl"
    torus1225().export(path)
    return path


def _wrist() -> str:
    position, quaternion = DEMO_HAND_WRIST
    return ",".join(repr(float(v)) for v in (*position, *quaternion))


def _joints() -> str:
    return ",".join(f"{k}={v!r}" for k, v in DEMO_HAND_JOINTS.items())


def _hand_args(torus_stl: Path) -> list[str]:
    return [
        "plan",
        str(torus_stl),
        "--hand",
        str(demo_hand_path()),
        "--wrist",
        _wrist(),
        "--joints",
        _joints(),
        "--finger",
        DEMO_HAND_FREE,
        "--table",
        "-0.02",
        "--quiet",
    ]


def _without(argv: list[str], option: str) -> list[str]:
    i = argv.index(option)
    return argv[:i] + argv[i + 2 :]


def test_hand_lists_the_fingers_and_joints(capsys: Any) -> None:
    assert main(["hand", str(demo_hand_path()), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    hand = demo_hand()
    assert [f["name"] for f in doc["fingers"]] == list(hand.finger_names)
    assert [j["name"] for j in doc["joints"]] == list(hand.joint_names)
    assert all(j["lower"] <= j["upper"] for j in doc["joints"])
    assert main(["hand", str(demo_hand_path())]) == 0
    text = capsys.readouterr().out
    assert f"{len(hand.fingers)} fingers" in text and "joint ff_0: revolute" in text


def test_plan_with_a_hand_is_the_library_s_document(torus_stl: Path, capsys: Any) -> None:
    assert main([*_hand_args(torus_stl), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    pose = HandPose(demo_hand(), DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    table = Plane([0.0, 0.0, -0.02], [0.0, 0.0, 1.0])
    ref = plan(load_mesh(torus_stl), hand=pose, finger=DEMO_HAND_FREE, obstacles=[table])
    expected = ref.to_dict()
    assert doc["grasps"] == expected["grasps"] and doc["grasps"]
    assert all(
        set(g["joints"]) == set(demo_hand().finger(DEMO_HAND_FREE).joints) for g in doc["grasps"]
    )


def test_the_table_shows_each_grasp_s_joints(torus_stl: Path, capsys: Any) -> None:
    assert main(_hand_args(torus_stl)) == 0
    out = capsys.readouterr().out
    assert "     joints th_0=" in out


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda a: [*a, "--contact", "0.07,0,0"], "contact"),
        (
            lambda a: [x for i, x in enumerate(a) if x != "--finger" and a[i - 1] != "--finger"],
            "finger",
        ),
        (lambda a: [*a[:-1], "--finger", "pinky", "--quiet"], "finger"),
        (
            lambda a: [x for i, x in enumerate(a) if x != "--wrist" and a[i - 1] != "--wrist"],
            "wrist",
        ),
        (lambda a: [*a, "--joints", "th_9=0.1"], "joints"),
        (lambda a: [*a, "--joints", "ff_0=3.0"], "joints.ff_0"),
        # the viewer's hand panel has no --touching: refused before reaching any service
        (lambda a: [*a, "--touching", "ff,mf,rf", "--viewer", "http://127.0.0.1:9"], "viewer"),
    ],
)
def test_bad_hand_options_name_their_field(
    torus_stl: Path, capsys: Any, change: Any, field: str
) -> None:
    assert main(change(_hand_args(torus_stl))) == 2
    assert f"error: {field}:" in capsys.readouterr().err


def test_a_finger_name_without_a_hand(torus_stl: Path, capsys: Any) -> None:
    assert main(["plan", str(torus_stl), "--finger", "th", "--contact", "0,0,0"]) == 2
    assert "error: finger:" in capsys.readouterr().err


@pytest.mark.parametrize("bad", ["1,2,3", "a,b,c,d,e,f,g", "0,0,0,nan,0,0,1"])
def test_a_malformed_wrist_is_an_argparse_error(torus_stl: Path, capsys: Any, bad: str) -> None:
    with pytest.raises(SystemExit) as info:
        main(["plan", str(torus_stl), "--hand", "h.urdf", "--wrist", bad])
    assert info.value.code == 2
    assert "X,Y,Z,QW,QX,QY,QZ" in capsys.readouterr().err


def test_an_srdf_s_pairs_are_listed_and_used(torus_stl: Path, tmp_path: Path, capsys: Any) -> None:
    """``--srdf`` is load_hand's ``srdf``: ``hand`` lists the pairs, ``plan`` skips them (the
    library's document with the same exclusions)."""
    srdf = tmp_path / "demo.srdf"
    pairs = [("th_distal", "ff_distal"), ("th_middle", "ff_middle")]
    body = "".join(f'<disable_collisions link1="{a}" link2="{b}"/>' for a, b in pairs)
    srdf.write_text(f'<robot name="demo_hand">{body}</robot>')
    assert main(["hand", str(demo_hand_path()), "--srdf", str(srdf), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["excluded"] == sorted([sorted(p) for p in pairs])
    assert main(["hand", str(demo_hand_path()), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["excluded"] == []
    assert main([*_hand_args(torus_stl), "--srdf", str(srdf), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    hand = load_hand(demo_hand_path(), srdf=srdf)
    pose = HandPose(hand, DEMO_HAND_WRIST, DEMO_HAND_JOINTS)
    table = Plane([0.0, 0.0, -0.02], [0.0, 0.0, 1.0])
    ref = plan(load_mesh(torus_stl), hand=pose, finger=DEMO_HAND_FREE, obstacles=[table])
    assert doc["grasps"] == ref.to_dict()["grasps"]
    assert main(["hand", str(demo_hand_path()), "--srdf", str(tmp_path / "no.srdf")]) != 0
    assert "srdf" in capsys.readouterr().err


# ------------------------------------------------------------------ synthesize --hand


def test_synthesize_with_a_hand_prints_the_library_s_document(
    torus_stl: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``synthesize MESH --hand MODEL --json``: the document of ``synthesize(mesh, hand=...)``
    (a budget far beyond the work of 3 attempts: the search ends on its own)."""
    argv = ["synthesize", str(torus_stl), "--hand", str(demo_hand_path()), "--count", "2"]
    argv += ["--attempts", "3", "--table", "-0.02", "--time-budget", "600", "--quiet", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    from planner import synthesize

    lib = synthesize(
        load_mesh(torus_stl), hand=load_hand(demo_hand_path()), count=2, attempts=3,
        obstacles=[Plane((0.0, 0.0, -0.02), (0.0, 0.0, 1.0))], clock=lambda: 0.0,
    ).to_dict()  # fmt: skip
    assert doc["grasps"] and doc["hand"] == "demo_hand"
    assert {**doc, "timings_ms": {}} == {**lib, "timings_ms": {}}
    assert main(argv[:-1]) == 0  # the table
    out = capsys.readouterr().out
    assert "grasps of hand demo_hand (ff, mf, rf, th" in out and "wrist x,y,z" in out


def test_synthesize_with_a_hand_names_what_is_wrong(
    torus_stl: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["synthesize", str(torus_stl), "--hand", str(demo_hand_path()), "--fingers", "3"]
    assert main([*argv, "--quiet"]) == 2
    assert "fingers: with a hand every finger touches" in capsys.readouterr().err
    assert main(["synthesize", str(torus_stl), "--srdf", "x.srdf", "--quiet"]) == 2
    assert "srdf" in capsys.readouterr().err


def test_synthesize_simulate_attaches_the_verdicts(
    torus_stl: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``synthesize MESH --hand MODEL --simulate``: each grasp of the document carries its
    simulation (the torus's collision model stubbed as its hull: the plumbing, not CoACD)."""
    pytest.importorskip("mujoco")
    import numpy as np

    from planner.hands.sim_scene import ConvexPieces
    from planner.synthesis import hand_entry

    monkeypatch.setattr(
        hand_entry,
        "object_pieces",
        lambda mesh, method: ConvexPieces((np.asarray(mesh.vertices),), "hull"),
    )
    argv = ["synthesize", str(torus_stl), "--hand", str(demo_hand_path()), "--count", "1"]
    argv += ["--attempts", "1", "--time-budget", "600", "--quiet", "--simulate"]
    assert main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["grasps"] and all(isinstance(g["simulated"]["holds"], bool) for g in doc["grasps"])
    assert doc["simulated"]["grasps"] == len(doc["grasps"])
    assert main(argv) == 0
    assert "simulated: " in capsys.readouterr().out
    assert main(["synthesize", str(torus_stl), "--simulate", "--quiet"]) == 2
    assert "simulate: --simulate checks a hand's grasps" in capsys.readouterr().err
