"""Whether an episode starts the task LIBERO describes: after the init state is set and the
wait steps have run, every initial relation of the BDDL problem between two objects holds
(LIBERO's own predicates, e.g. ``On(bowl, ramekin)``) and every object is at rest.

Relations to placement regions (``On(plate, main_table_plate_region)``) are reported but
not required: they name where LIBERO's sampler drew a position, and LIBERO's region test
(the object's centre inside the region's site, within a few millimetres of height) is not
meant to hold after objects settle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: an object moving faster than this after the wait steps is still settling (m/s)
REST_SPEED = 0.02


@dataclass(frozen=True)
class Premise:
    """The premise of one episode start.

    Attributes:
        relations: each object-object initial relation and whether it holds.
        region_relations: each relation to a region and whether it holds (not required).
        speeds: each object's and fixture's linear speed (m/s).
    """

    relations: tuple[tuple[tuple[str, ...], bool], ...]
    region_relations: tuple[tuple[tuple[str, ...], bool], ...] = field(default=())
    speeds: tuple[tuple[str, float], ...] = field(default=())

    @property
    def failed_relations(self) -> list[tuple[str, ...]]:
        return [r for r, ok in self.relations if not ok]

    @property
    def moving(self) -> list[str]:
        return [n for n, v in self.speeds if v > REST_SPEED]

    @property
    def holds(self) -> bool:
        return not self.failed_relations and not self.moving


def check_premise(env) -> Premise:
    """The premise of the episode ``env`` (a :class:`~tfp_bench.envs.libero.env.LiberoEnv`,
    just reset) starts from."""
    e = env.sim_env
    names = set(env.task.movable())
    rels, regions = [], []
    for rel in e.parsed_problem["initial_state"]:
        ok = bool(e._eval_predicate(rel))
        args = tuple(str(a) for a in rel)
        (rels if all(a in names for a in rel[1:]) else regions).append((args, ok))
    return Premise(tuple(rels), tuple(regions), tuple(env._speeds().items()))
