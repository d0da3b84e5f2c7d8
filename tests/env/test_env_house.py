"""One house resolver and one HouseInfo, whichever way a house is named."""

from pathlib import Path

import pytest

from mjembodied import houses
from mjembodied.env.house import HouseInfo, resolve_house, shipped_houses

HOUSE = Path(__file__).parent / "fixtures" / "tiny_house"


def test_every_way_of_naming_a_house_resolves_to_its_folder():
    name = shipped_houses()[0]
    folder = resolve_house(name)
    assert (folder / "house.xml").is_file() and houses.path(name) == folder
    assert resolve_house(None) == folder  # the first shipped house
    assert resolve_house(HOUSE) == resolve_house(str(HOUSE / "house.xml")) == HOUSE.resolve()
    assert houses.path(str(HOUSE)) == HOUSE.resolve()
    assert houses.shipped() == shipped_houses()


def test_one_houseinfo_from_load_and_validate():
    folder = resolve_house(shipped_houses()[0])
    loaded, checked = HouseInfo.load(folder), houses.validate(folder)
    assert type(checked) is HouseInfo and houses.HouseInfo is HouseInfo
    assert [o.id for o in loaded.objects] == [o.id for o in checked.objects]
    assert checked.dir == folder.resolve() and checked.xml == folder.resolve() / "house.xml"
    assert checked.meta["rooms"][0]["id"] == checked.rooms[0].id
    obj = checked.objects[0]
    assert checked.object(obj.id) is obj
    with pytest.raises(ValueError, match="did you mean"):
        checked.object(obj.id + "x")
    assert checked.model().ngeom > 0


def test_bad_names_say_what_to_pass(tmp_path):
    with pytest.raises(ValueError, match="not a folder and not a shipped house.*did you mean"):
        resolve_house(shipped_houses()[0] + "x")
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "house.xml").write_text("<mujoco/>")
    with pytest.raises(ValueError, match="lacks house.json"):
        houses.path(tmp_path / "half")
    with pytest.raises(ValueError, match="only when `house` is a seed"):
        resolve_house(str(HOUSE), n_rooms=3)
