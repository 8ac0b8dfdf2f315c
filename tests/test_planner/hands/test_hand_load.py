"""load_hand: what it reads from a URDF or MJCF file (joints, limits, links, shapes, fingers,
their names and fingertips), meshes resolved inside the model's folder only, and every error
with its field."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hand_models import two_finger_urdf, write

from planner import InputError, demo_hand, load_hand
from planner.hands import Joint, Link, Shape
from planner.hands.demo import demo_hand_mjcf, demo_hand_path, demo_hand_urdf
from planner.hands.fingers import find_fingers

ROOT = Path(__file__).resolve().parents[3]


def test_the_committed_demo_files_are_what_the_generators_write() -> None:
    assert demo_hand_path("urdf").read_text() == demo_hand_urdf()
    assert demo_hand_path("mjcf").read_text() == demo_hand_mjcf()


@pytest.mark.parametrize("kind", ["urdf", "mjcf"])
def test_the_demo_hand_as_read(kind: str) -> None:
    hand = load_hand(demo_hand_path(kind))
    assert hand.name == "demo_hand"
    assert hand.dof == 16 and hand.palm == "palm"
    assert sorted(hand.finger_names) == ["ff", "mf", "rf", "th"]
    for finger in hand.fingers:
        assert finger.joints == tuple(f"{finger.name}_{i}" for i in range(4))
        assert finger.tip.link == f"{finger.name}_distal"
        assert finger.tip.offset == pytest.approx((0.0, 0.0, 0.03), abs=1e-12)
        assert finger.tip.radius == pytest.approx(0.012)
    ff1 = hand.joints[hand.joint_index("ff_1")]
    assert (ff1.kind, ff1.lower, ff1.upper) == ("revolute", -0.2, 1.6)
    assert np.allclose(ff1.axis, [0.0, 1.0, 0.0])
    palm = hand.links[hand.link_index("palm")]
    assert palm.joint == -1 and palm.parent is None
    assert [s.kind for s in palm.shapes] == ["box"]
    assert palm.shapes[0].size == pytest.approx((0.012, 0.045, 0.05))
    distal = hand.links[hand.link_index("th_distal")]
    assert sorted(s.kind for s in distal.shapes) == ["capsule", "sphere"]
    assert distal.parent == "th_middle"
    if kind == "urdf":
        assert ff1.effort == pytest.approx(0.7)


def test_the_demo_hand_pickles() -> None:
    hand = demo_hand()
    again = pickle.loads(pickle.dumps(hand))
    assert again.finger_names == hand.finger_names
    assert np.array_equal(again.lower, hand.lower)


def test_a_continuous_joint_is_revolute_over_a_full_turn(tmp_path: Path) -> None:
    hand = load_hand(write(tmp_path, two_finger_urdf(middle_kind="continuous")))
    joint = hand.joints[hand.joint_index("b_j1")]
    assert (joint.kind, joint.continuous, joint.lower, joint.upper) == (
        "revolute",
        True,
        -math.pi,
        math.pi,
    )


def test_fingers_without_a_common_prefix_are_named_by_their_tip(tmp_path: Path) -> None:
    hand = load_hand(write(tmp_path, two_finger_urdf(names=("x", "y"))))
    assert hand.finger_names == ("x", "y")  # "x_j0".."x_j2": the prefix "x"
    text = two_finger_urdf().replace('name="a_j1"', 'name="knuckle"')
    hand = load_hand(write(tmp_path, text))
    assert hand.finger_names == ("a_l2", "b")
    assert hand.palm == "palm"


@pytest.mark.parametrize(
    "tip, offset, radius",
    [
        ('<sphere radius="0.01"/>', (0.0, 0.0, 0.0), 0.01),
        ('<capsule radius="0.008" length="0.04"/>', (0.0, 0.0, 0.02), 0.008),
        ('<cylinder radius="0.009" length="0.05"/>', (0.0, 0.0, 0.025), 0.009),
        ('<box size="0.02 0.016 0.06"/>', (0.0, 0.0, 0.022), 0.008),
    ],
)
def test_fingertips_come_from_the_tip_link_s_geometry(
    tmp_path: Path, tip: str, offset: tuple[float, float, float], radius: float
) -> None:
    """Both ends of a capsule are equally far from an origin at its centre: the shape's own
    +z end is taken (max keeps the first); the rule's far end shows in the moved shapes of
    the demo hand."""
    hand = load_hand(write(tmp_path, two_finger_urdf(tip=tip)))
    assert hand.finger("a").tip.offset == pytest.approx(offset, abs=1e-12)
    assert hand.finger("a").tip.radius == pytest.approx(radius)


def test_the_far_end_of_a_moved_capsule(tmp_path: Path) -> None:
    text = two_finger_urdf(tip="X").replace(
        "<collision><geometry>X</geometry></collision>",
        '<collision><origin xyz="0 0 -0.03"/><geometry>'
        '<capsule radius="0.008" length="0.04"/></geometry></collision>',
    )
    hand = load_hand(write(tmp_path, text))
    assert hand.finger("a").tip.offset == pytest.approx((0.0, 0.0, -0.05), abs=1e-12)


def test_given_fingertips_replace_the_derived_ones() -> None:
    spec = {"th": {"link": "th_middle", "offset": [0.0, 0.01, 0.02], "radius": 0.009}}
    hand = load_hand(demo_hand_path("urdf"), fingertips=spec)
    tip = hand.finger("th").tip
    assert (tip.link, tip.offset, tip.radius) == ("th_middle", (0.0, 0.01, 0.02), 0.009)
    assert hand.finger("ff").tip.link == "ff_distal"
    default = load_hand(
        demo_hand_path("urdf"), fingertips={"ff": {"offset": [0, 0, 0], "radius": 1}}
    )
    assert default.finger("ff").tip.link == "ff_distal"


def _stl(path: Path) -> None:
    trimesh.creation.box(extents=(1.0, 2.0, 3.0)).export(path)


def test_meshes_are_read_scaled_and_package_paths_resolved_inside(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    _stl(tmp_path / "meshes" / "palm.stl")
    for reference in ("meshes/palm.stl", "package://mine/meshes/palm.stl"):
        mesh = f'<mesh filename="{reference}" scale="0.01 0.02 0.03"/>'
        hand = load_hand(write(tmp_path, two_finger_urdf(mesh=mesh)))
        shape = next(s for s in hand.links[hand.link_index("palm")].shapes if s.kind == "mesh")
        assert shape.vertices is not None
        extent = shape.vertices.max(axis=0) - shape.vertices.min(axis=0)
        assert extent == pytest.approx((0.01, 0.04, 0.09))


@pytest.mark.parametrize(
    "reference, message",
    [
        ("../outside.stl", "outside the model's folder"),
        ("package://pkg/../../outside.stl", "outside the model's folder"),
        ("/etc/passwd", "outside the model's folder"),
        ("link_to_outside.stl", "outside the model's folder"),
        ("meshes/missing.stl", "not found"),
    ],
)
def test_mesh_paths_never_leave_the_model_s_folder(
    tmp_path: Path, reference: str, message: str
) -> None:
    folder = tmp_path / "model"
    folder.mkdir()
    _stl(tmp_path / "outside.stl")
    (folder / "link_to_outside.stl").symlink_to(tmp_path / "outside.stl")
    text = two_finger_urdf(mesh=f'<mesh filename="{reference}"/>')
    with pytest.raises(InputError, match=message) as info:
        load_hand(write(folder, text))
    assert info.value.field == "mesh"
    assert "link 'palm'" in str(info.value) and reference in str(info.value)


def _planar() -> str:
    text = two_finger_urdf()
    return text.replace('name="b_j1" type="revolute"', 'name="b_j1" type="planar"')


def _floating() -> str:
    text = two_finger_urdf()
    return text.replace('name="b_j1" type="revolute"', 'name="b_j1" type="floating"')


def _one_chain() -> str:
    text = two_finger_urdf()
    cut = text.index('<link name="b_l0">')
    return text[:cut] + "</robot>"


BAD_MODELS = [
    ("not xml", "path", "is not a URDF or MJCF file"),
    ("<svg></svg>", "path", "has <svg>"),
    ('<robot name="x"><joint name="j" type="revolute"/></robot>', "path", "does not load"),
    ('<robot name="x"><link name="a"/></robot>', "path", "no fingers"),
    (_one_chain(), "path", "no fingers"),
    (_planar(), "path", "degrees of freedom"),
    (_floating(), "path", "degrees of freedom"),
    (two_finger_urdf(tip=""), "fingertips", "has no collision geometry"),
    # urdfdom skips a collision element it cannot read, saying so on stderr only
    (two_finger_urdf(mesh='<cone radius="0.01" length="0.02"/>'), "path", "could be read"),
]


@pytest.mark.parametrize(
    "text, field, message",
    BAD_MODELS,
    ids=[
        "text",
        "svg",
        "broken",
        "no joints",
        "one chain",
        "planar",
        "floating",
        "no tip",
        "unreadable geometry",
    ],
)
def test_bad_models_are_refused_with_their_field(
    tmp_path: Path, text: str, field: str, message: str
) -> None:
    with pytest.raises(InputError, match=message) as info:
        load_hand(write(tmp_path, text))
    assert info.value.field == field


def test_a_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is not a file") as info:
        load_hand(tmp_path / "nothing.urdf")
    assert info.value.field == "path"


def test_an_mjcf_include_is_refused(tmp_path: Path) -> None:
    text = '<mujoco model="m"><include file="other.xml"/><worldbody/></mujoco>'
    with pytest.raises(InputError, match="include") as info:
        load_hand(write(tmp_path, text, "hand.xml"))
    assert info.value.field == "path"


@pytest.mark.parametrize(
    "fingertips, field",
    [
        ({"zz": {"offset": [0, 0, 0], "radius": 0.01}}, "fingertips"),
        ({"th": {"link": "nope", "offset": [0, 0, 0], "radius": 0.01}}, "fingertips.th.link"),
        ({"th": {"link": "ff_distal", "offset": [0, 0, 0], "radius": 0.01}}, "fingertips.th.link"),
        ({"th": {"offset": [0, 0], "radius": 0.01}}, "fingertips.th.offset"),
        ({"th": {"offset": [0, 0, 0], "radius": -1}}, "fingertips.th.radius"),
        ({"th": {"offset": [0, 0, 0]}}, "fingertips.th"),
        ({"th": {"offset": [0, 0, 0], "radius": 1, "colour": 2}}, "fingertips.th"),
        ({"th": "tip"}, "fingertips.th"),
    ],
)
def test_bad_fingertips_are_refused_with_their_field(fingertips: dict, field: str) -> None:
    with pytest.raises(InputError) as info:
        load_hand(demo_hand_path("urdf"), fingertips=fingertips)
    assert info.value.field == field


def test_the_library_imports_and_moves_a_hand_without_pinocchio(tmp_path: Path) -> None:
    """FK and IK need numpy only; load_hand says how to install what it needs."""
    (tmp_path / "hand.pickle").write_bytes(pickle.dumps(demo_hand()))
    code = (
        "import sys, pickle\n"
        "sys.modules['pinocchio'] = None\n"
        "import planner\n"
        f"hand = pickle.loads(open({str(tmp_path / 'hand.pickle')!r}, 'rb').read())\n"
        "tips = planner.fingertip_centres(hand, 'th', hand.neutral())\n"
        "assert planner.solve_ik(hand, 'th', tips).converged.all()\n"
        "try:\n"
        "    planner.demo_hand()\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "pip install 'grasp-planner[hands]'" in out.stdout


def _synthetic(names: list[list[str]]) -> tuple[tuple[Joint, ...], tuple[Link, ...]]:
    """Fingers of the given joint names on a palm, each tip a sphere."""
    joints: list[Joint] = []
    links = [Link("palm", -1, np.eye(4))]
    for n, chain in enumerate(names):
        parent, parent_link = -1, "palm"
        for j, name in enumerate(chain):
            joints.append(Joint(name, "revolute", parent, np.eye(4), [0, 1, 0], -1.0, 1.0))
            last = j == len(chain) - 1
            shapes = (Shape("sphere", (0.01,)),) if last else ()
            links.append(Link(f"link_{n}_{j}", len(joints) - 1, np.eye(4), shapes, parent_link))
            parent, parent_link = len(joints) - 1, links[-1].name
    return tuple(joints), tuple(links)


@pytest.mark.parametrize(
    "names, expected",
    [
        ([["rh_THJ5", "rh_THJ4"], ["rh_FFJ4", "rh_FFJ3"]], ["rh_TH", "rh_FF"]),
        ([["joint_0.0", "joint_1.0"], ["joint_4.0", "joint_5.0"]], ["link_0_1", "link_1_1"]),
        ([["12", "13"], ["0", "1"]], ["link_0_1", "link_1_1"]),
        ([["th_joint_1", "th_joint_2"], ["index_1", "index_2"]], ["th", "index"]),
        ([["f_a", "f_b"], ["f_c", "f_d"]], ["link_0_1", "link_1_1"]),
        ([["solo"], ["x1", "x2"]], ["link_0_0", "x"]),
    ],
)
def test_the_naming_rule(names: list[list[str]], expected: list[str]) -> None:
    joints, links = _synthetic(names)
    fingers, palm = find_fingers(joints, links)
    assert [f.name for f in fingers] == expected
    assert palm == "palm"


def _mjcf_with_mesh(folder: Path, reference: str) -> Path:
    """The demo MJCF with a mesh asset (under ``compiler meshdir="meshes"``) on its palm."""
    text = demo_hand_mjcf().replace(
        '<compiler angle="radian" autolimits="true"/>',
        '<compiler angle="radian" autolimits="true" meshdir="meshes"/>\n'
        f'  <asset><mesh name="cube" file="{reference}" scale="0.01 0.02 0.03"/></asset>',
    )
    text = text.replace('pos="0 0 0.05"/>', 'pos="0 0 0.05"/><geom type="mesh" mesh="cube"/>', 1)
    return write(folder, text, "hand.xml")


def test_an_mjcf_mesh_is_read_from_its_meshdir_and_scaled(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    _stl(tmp_path / "meshes" / "cube.stl")
    hand = load_hand(_mjcf_with_mesh(tmp_path, "cube.stl"))
    shape = next(s for s in hand.links[hand.link_index("palm")].shapes if s.kind == "mesh")
    assert shape.vertices is not None
    extent = shape.vertices.max(axis=0) - shape.vertices.min(axis=0)
    assert extent == pytest.approx((0.01, 0.04, 0.09))


@pytest.mark.parametrize(
    "reference, message",
    [("../../outside.stl", "outside the model's folder"), ("missing.stl", "not found")],
)
def test_an_mjcf_mesh_outside_its_folder_or_missing_is_refused(
    tmp_path: Path, reference: str, message: str
) -> None:
    folder = tmp_path / "model"
    (folder / "meshes").mkdir(parents=True)
    _stl(tmp_path / "outside.stl")
    with pytest.raises(InputError, match=message) as info:
        load_hand(_mjcf_with_mesh(folder, reference))
    assert info.value.field == "mesh"
    assert "link 'palm'" in str(info.value) and reference in str(info.value)
