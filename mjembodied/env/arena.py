"""The house as a composer Arena: ``house.xml`` loaded through dm_control's MJCF parser."""

from __future__ import annotations

from pathlib import Path

from dm_control import composer, mjcf


class HouseArena(composer.Arena):
    """A house folder as the root entity; physics and visual settings are set here.

    ``timestep`` (s) and the ``implicitfast`` integrator suit the velocity-actuated base;
    off-screen MSAA is off (CPU rendering); ``shadowsize`` overrides the house's shadow map.
    """

    def _build(self, house_dir, timestep: float = 0.02, name: str | None = None,
               shadowsize: int | None = None):
        house_dir = Path(house_dir)
        try:
            self._mjcf_root = mjcf.from_path(str(house_dir / "house.xml"))
        except Exception as e:  # parse errors name the element; say which file
            raise ValueError(f"cannot load {house_dir / 'house.xml'} as MJCF: {e}") from e
        if name:
            self._mjcf_root.model = name
        opt = self._mjcf_root.option
        opt.timestep = timestep
        opt.integrator = "implicitfast"
        opt.gravity = [0, 0, -9.81]
        vis = self._mjcf_root.visual
        vis.quality.offsamples = 0
        if shadowsize is not None:  # only when shadows are wanted; the house's value otherwise
            vis.quality.shadowsize = int(shadowsize)
        vis.map.znear = 0.01
        self.house_dir = house_dir

    def check_semantics(self, house) -> None:
        """Refuse a ``house.json`` (``house``: its HouseInfo) that names geoms or textures
        house.xml does not define, or objects in rooms it does not list: the two files of
        the folder disagree (edited by hand, or from different houses)."""
        rooms = {r.id for r in house.rooms}
        for obj in house.objects:
            for kind, names in (("geom", obj.geoms), ("texture", obj.textures)):
                missing = [n for n in names if self._mjcf_root.find(kind, n) is None]
                if missing:
                    raise ValueError(
                        f"{self.house_dir / 'house.json'} disagrees with house.xml: object "
                        f"{obj.id!r} names {kind}s {missing} that house.xml does not define; "
                        "the two files must come from the same house (rebuild it with "
                        "`mjembodied house build`, or fix house.json)")
            if rooms and obj.room and obj.room not in rooms:
                raise ValueError(f"{self.house_dir / 'house.json'}: object {obj.id!r} is in room "
                                 f"{obj.room!r}, which its 'rooms' list does not have")
