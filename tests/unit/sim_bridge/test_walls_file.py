"""Walls files (docs/mavlink.md s.8): planes, finite walls, poles and boxes; the floor is an attribute."""
from pathlib import Path

import pytest

from arq_contracts.errors import UserError
from sim_bridge.dynamics import Box, FiniteWall, Pole, Wall
from sim_bridge.world import World, WorldConfig
from sim_bridge.world_option import load_walls, resolve_world

DOCS_WORLD = Path(__file__).resolve().parents[3] / "docs" / "worlds" / "poles.toml"


def _load(tmp_path, text):
    f = tmp_path / "w.toml"
    f.write_text(text)
    return load_walls(str(f))


def test_every_table_and_its_defaults(tmp_path):
    walls = _load(tmp_path, """
floor = false
[[wall]]
normal_nwu = [0, 0, -1]
offset_m = -0.5
floor = true
name = "deck"
[[wall]]
normal_nwu = [1, 0, 0]
offset_m = 2.75
friction_axis_nwu = [0, 0, 2]
[[finite_wall]]
center_nwu_m = [3, 0, 1]
normal_nwu = [1, 0, 0]
width_m = 2
height_m = 2.5
[[pole]]
center_xy_m = [2.8, 0.134]
radius_m = 0.05
z_max_m = 3
mu = 0.3
[[box]]
center_nwu_m = [4, 1, 0.5]
size_m = [1, 2, 1]
yaw_deg = 30
k_c_N_m = 1.2e5
""")
    assert [type(w) for w in walls] == [Wall, Wall, FiniteWall, Pole, Box]
    assert [w.name for w in walls] == ["deck", "wall1", "finite_wall0", "pole0", "box0"]
    assert [w.floor for w in walls] == [True, False, False, False, False]
    assert walls[1].friction_axis_nwu == (0.0, 0.0, 1.0)
    fw = walls[2]
    assert fw.thickness_m == 0.1 and fw.up_nwu == (0.0, 0.0, 1.0) and fw.offset_m == 3.0
    assert walls[3].z_min_m == 0.0 and walls[3].mu == 0.3 and walls[3].center_xy_m == (2.8, 0.134)
    assert walls[4].yaw_deg == 30.0 and walls[4].k_c_N_m == 1.2e5


@pytest.mark.parametrize("text, needle", [
    ("[[pole]]\ncenter_xy_m = [0, 0]\nradius_m = 0.05\nz_max_m = 2\nrad = 1\n", r"pole[0] has unknown key(s) ['rad']"),
    ("[[pole]]\ncenter_xy_m = [0, 0]\nz_max_m = 2\n", "pole[0] needs 'radius_m'"),
    ("[[pole]]\ncenter_xy_m = [0, 0]\nradius_m = 'thin'\nz_max_m = 2\n", "pole[0].radius_m must be a number, got 'thin'"),
    ("[[pole]]\ncenter_xy_m = [0, 0]\nradius_m = -0.05\nz_max_m = 2\n", "pole[0]: pole0.radius_m must be > 0"),
    ("[[pole]]\ncenter_xy_m = [0, 0, 1]\nradius_m = 0.05\nz_max_m = 2\n", "pole[0].center_xy_m must be a list of 2 numbers"),
    ("[[pole]]\ncenter_xy_m = [0, 0]\nradius_m = 0.5\nz_max_m = 0.6\n", "z_max_m - z_min_m must be at least 2 radius_m"),
    ("[[box]]\ncenter_nwu_m = [0, 0, 0]\nsize_m = [1, 0, 1]\n", "box[0]: box0.size_m[1] must be > 0"),
    ("[[box]]\ncenter_nwu_m = [0, 0]\nsize_m = [1, 1, 1]\n", "box[0].center_nwu_m must be a list of 3 numbers"),
    ("[[finite_wall]]\ncenter_nwu_m = [0, 0, 0]\nnormal_nwu = [0, 0, 1]\nwidth_m = 1\nheight_m = 1\n",
     "up_nwu must not be parallel to normal_nwu"),
    ("[[finite_wall]]\ncenter_nwu_m = [0, 0, 0]\nnormal_nwu = [1, 0, 0]\nwidth_m = 1\n", "finite_wall[0] needs 'height_m'"),
    ("[[wall]]\nnormal_nwu = [1, 0, 0]\noffset_m = 1\nfloor = 1\n", "wall[0].floor must be true or false, got 1"),
    ("[[wall]]\nnormal_nwu = [1, 0, 0]\noffset_m = 1\nfriction_axis_nwu = [1, 0, 0]\n", "friction_axis_nwu must lie in the wall's plane"),
    ("[[box]]\ncenter_nwu_m = [0, 0, 0]\nsize_m = [1, 1, 1]\nfriction_axis_nwu = [0, 0, 0]\n", "friction_axis_nwu must be a non-zero 3-vector"),
    ("[[box]]\nname = 'floor'\ncenter_nwu_m = [0, 0, 0]\nsize_m = [1, 1, 1]\n", "two surfaces are named 'floor'"),
    ("pole = 3\n", "'pole' must be an array of tables ([[pole]])"),
    ("[[cylinder]]\nradius_m = 1\n", "unknown key(s) ['cylinder'] (expected 'floor', [[wall]], [[finite_wall]], [[pole]], [[box]])"),
])
def test_bad_files_are_one_line_errors_naming_the_key(tmp_path, text, needle):
    with pytest.raises(UserError) as exc:
        _load(tmp_path, text)
    msg = str(exc.value)
    assert needle in msg and "w.toml" in msg and "\n" not in msg


def test_the_floor_is_an_attribute_not_a_name():
    """A surface named "floor" that is not marked as one counts as a wall; a marked box top is the floor."""
    named = Wall((0.0, 0.0, -1.0), 0.0, name="floor")  # floor=False
    world = World(WorldConfig(robot="quad", walls=(named,)))
    world.advance(0.05)
    assert world.truth().first_contact_t_s is not None  # resting on it is a wall contact
    deck = Box(center_nwu_m=(0.0, 0.0, -0.25), size_m=(3.0, 3.0, 0.5), floor=True, name="deck")
    pole = Pole(center_xy_m=(5.0, 0.0), radius_m=0.05, z_max_m=3.0)
    world = World(WorldConfig(robot="quad", walls=(deck, pole), start_pos_nwu_m=(0.0, 0.0, 0.01)))
    world.advance(0.3)
    t = world.truth()
    assert "deck" in t.first_contact_by_wall_t_s and t.first_contact_t_s is None


def test_the_docs_example_world():
    """docs/worlds/poles.toml: the floor, a pole whose front is 2.75 m ahead in line with arm 1's motor, a panel."""
    walls = resolve_world(str(DOCS_WORLD))
    assert [(type(w), w.name, w.floor) for w in walls] == [(Wall, "floor", True), (FiniteWall, "panel", False),
                                                           (Pole, "pole", False)]
    pole = walls[2]
    assert pole.center_xy_m[0] - pole.radius_m == pytest.approx(2.75)
    assert pole.center_xy_m[1] == pytest.approx(0.19 / 2 ** 0.5, abs=1e-3)


def test_the_collision_experiments_wall_friction_goes_to_every_surface_but_the_floor():
    from arq_experiments.collision import trial_walls

    walls = trial_walls("paper", 0.3, world=resolve_world(str(DOCS_WORLD)))
    ground, panel, pole = walls
    assert ground.floor and ground.friction_axis_nwu is None and ground.mu == 0.8
    for w in (panel, pole):
        assert w.friction_axis_nwu == (0.0, 0.0, 1.0) and w.mu == 0.3
